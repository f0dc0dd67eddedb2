//! An XBee 802.15.4 radio's AT settings as the real module keeps them, for the emulated radios of
//! the firmware-in-the-loop link (and the tests of `srs radio check`).
//!
//! Three copies, as on the module: the *active* settings the radio runs with, the *pending* ones a
//! set changes (applied by `AC`, or at once by a 0x08 command or a remote command with the apply
//! option), and the *saved* ones `WR` writes to flash, which a power cycle restores. Numeric
//! values are big-endian and may come with leading zeros or fewer bytes; a query returns the
//! width the module uses. Ranges are those of the XBee/XBee-PRO S2C 802.15.4 user guide.

use srs_wire::at_status;

/// The settings `srs radio check` compares (and `NI`, for a readable name).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct XbeeSettings {
    /// API mode: 0 transparent, 1 API, 2 API with escaping.
    pub ap: u8,
    /// Serial rate code: 0 = 1200 … 7 = 115200, 8 = 230400 baud.
    pub bd: u8,
    /// Channel, 0x0B–0x1A.
    pub ch: u8,
    /// PAN id.
    pub id: u16,
    /// 16-bit source address (0xFFFF or 0xFFFE: 64-bit addressing only).
    pub my: u16,
    /// Destination address, high 32 bits.
    pub dh: u32,
    /// Destination address, low 32 bits.
    pub dl: u32,
    /// Coordinator enable.
    pub ce: u8,
    /// Node identifier, up to 20 printable ASCII characters.
    pub ni: String,
}

impl Default for XbeeSettings {
    /// Digi's factory defaults.
    fn default() -> Self {
        Self {
            ap: 0,
            bd: 3,
            ch: 0x0C,
            id: 0x3332,
            my: 0,
            dh: 0,
            dl: 0,
            ce: 0,
            ni: " ".to_owned(),
        }
    }
}

/// The baud rate of a `BD` code.
pub const fn baud_of(bd: u8) -> Option<u32> {
    Some(match bd {
        0 => 1200,
        1 => 2400,
        2 => 4800,
        3 => 9600,
        4 => 19200,
        5 => 38400,
        6 => 57600,
        7 => 115_200,
        8 => 230_400,
        _ => return None,
    })
}

/// The `BD` code of a baud rate.
pub fn bd_of(baud: u32) -> Option<u8> {
    (0..=8).find(|&c| baud_of(c) == Some(baud))
}

/// The answer to one AT command: a status of [`srs_wire::at_status`] and, for a query, the value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AtReply {
    /// [`srs_wire::at_status`] code.
    pub status: u8,
    /// The value queried; empty after a set or a refusal.
    pub data: Vec<u8>,
}

impl AtReply {
    fn ok(data: Vec<u8>) -> Self {
        Self {
            status: at_status::OK,
            data,
        }
    }
    fn status(status: u8) -> Self {
        Self {
            status,
            data: Vec::new(),
        }
    }
}

/// One radio.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct XbeeRadio {
    /// What the radio runs with.
    pub active: XbeeSettings,
    /// What the sets so far make it, once applied (`AC`).
    pub pending: XbeeSettings,
    /// In flash (`WR`): what a power cycle restores.
    pub saved: XbeeSettings,
    /// `SH`/`SL`: the factory 64-bit serial number.
    pub serial: u64,
    /// `VR`: firmware version (0x2003 is an S2C 802.15.4 release).
    pub firmware: u16,
    /// `HV`: hardware version.
    pub hardware: u16,
}

/// A big-endian value of 1 to `max` bytes (leading zeros allowed).
fn number(parameter: &[u8], max_bytes: usize) -> Option<u64> {
    let digits = parameter.iter().skip_while(|b| **b == 0).count();
    if parameter.is_empty() || digits > max_bytes || parameter.len() > 8 {
        return None;
    }
    srs_wire::at_value_u64(parameter)
}

impl XbeeRadio {
    /// A radio with factory settings, active and saved.
    pub fn new(serial: u64) -> Self {
        Self {
            active: XbeeSettings::default(),
            pending: XbeeSettings::default(),
            saved: XbeeSettings::default(),
            serial,
            firmware: 0x2003,
            hardware: 0x2241,
        }
    }

    /// A radio whose flash already holds `settings` (as configured before a run).
    pub fn configured(serial: u64, settings: XbeeSettings) -> Self {
        Self {
            active: settings.clone(),
            pending: settings.clone(),
            saved: settings,
            ..Self::new(serial)
        }
    }

    /// Off and on again: what was written with `WR` comes back, the rest is lost.
    pub fn power_cycle(&mut self) {
        self.active = self.saved.clone();
        self.pending = self.saved.clone();
    }

    /// Runs one AT command: a query without `parameter`, a set with it. `apply` is true for a
    /// 0x08 command and a remote command with the apply option (false: queued until `AC`).
    pub fn at(&mut self, command: [u8; 2], parameter: &[u8], apply: bool) -> AtReply {
        let query = parameter.is_empty();
        let reply = match &command {
            b"VR" | b"HV" | b"SH" | b"SL" if !query => AtReply::status(at_status::ERROR),
            b"VR" => AtReply::ok(self.firmware.to_be_bytes().to_vec()),
            b"HV" => AtReply::ok(self.hardware.to_be_bytes().to_vec()),
            b"SH" => AtReply::ok(((self.serial >> 32) as u32).to_be_bytes().to_vec()),
            b"SL" => AtReply::ok((self.serial as u32).to_be_bytes().to_vec()),
            b"WR" => {
                self.saved = self.pending.clone();
                AtReply::ok(Vec::new())
            }
            b"AC" => {
                self.active = self.pending.clone();
                AtReply::ok(Vec::new())
            }
            b"RE" => {
                self.pending = XbeeSettings::default();
                AtReply::ok(Vec::new())
            }
            b"NI" if query => AtReply::ok(self.pending.ni.as_bytes().to_vec()),
            b"NI" => {
                let printable = parameter.iter().all(|b| (0x20..0x7F).contains(b));
                if parameter.len() > 20 || !printable {
                    AtReply::status(at_status::INVALID_PARAMETER)
                } else {
                    self.pending.ni = String::from_utf8_lossy(parameter).into_owned();
                    AtReply::ok(Vec::new())
                }
            }
            _ => self.numeric(command, parameter),
        };
        let changes = !query && reply.status == at_status::OK;
        if changes && apply && !matches!(&command, b"WR" | b"AC" | b"RE") {
            self.active = self.pending.clone();
        }
        reply
    }

    fn numeric(&mut self, command: [u8; 2], parameter: &[u8]) -> AtReply {
        let p = &mut self.pending;
        // (width of the value in a query answer, its range)
        let (width, lo, hi): (usize, u64, u64) = match &command {
            b"AP" => (1, 0, 2),
            b"BD" => (1, 0, 8),
            b"CH" => (1, 0x0B, 0x1A),
            b"ID" | b"MY" => (2, 0, 0xFFFF),
            b"DH" | b"DL" => (4, 0, 0xFFFF_FFFF),
            b"CE" => (1, 0, 1),
            _ => return AtReply::status(at_status::INVALID_COMMAND),
        };
        let current: u64 = match &command {
            b"AP" => p.ap.into(),
            b"BD" => p.bd.into(),
            b"CH" => p.ch.into(),
            b"ID" => p.id.into(),
            b"MY" => p.my.into(),
            b"DH" => p.dh.into(),
            b"DL" => p.dl.into(),
            _ => p.ce.into(),
        };
        if parameter.is_empty() {
            return AtReply::ok(current.to_be_bytes()[8 - width..].to_vec());
        }
        let Some(v) = number(parameter, width).filter(|v| (lo..=hi).contains(v)) else {
            return AtReply::status(at_status::INVALID_PARAMETER);
        };
        // In range for the field's type (checked just above).
        match &command {
            b"AP" => p.ap = v as u8,
            b"BD" => p.bd = v as u8,
            b"CH" => p.ch = v as u8,
            b"ID" => p.id = v as u16,
            b"MY" => p.my = v as u16,
            b"DH" => p.dh = v as u32,
            b"DL" => p.dl = v as u32,
            _ => p.ce = v as u8,
        }
        AtReply::ok(Vec::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queries_answer_with_the_modules_widths() {
        let mut r = XbeeRadio::new(0x0013_A200_4040_1122);
        assert_eq!(
            r.at(*b"SH", &[], true),
            AtReply::ok(vec![0x00, 0x13, 0xA2, 0x00])
        );
        assert_eq!(
            r.at(*b"SL", &[], true),
            AtReply::ok(vec![0x40, 0x40, 0x11, 0x22])
        );
        assert_eq!(r.at(*b"VR", &[], true).data, vec![0x20, 0x03]);
        assert_eq!(r.at(*b"ID", &[], true).data, vec![0x33, 0x32]);
        assert_eq!(r.at(*b"CH", &[], true).data, vec![0x0C]);
        assert_eq!(r.at(*b"BD", &[], true).data, vec![0x03]);
        assert_eq!(r.at(*b"NI", &[], true).data, b" ".to_vec());
    }

    #[test]
    fn a_set_is_pending_until_applied_and_lost_unless_written() {
        let mut r = XbeeRadio::new(1);
        // Queued (0x09, or a remote command without the apply option): pending only.
        assert_eq!(r.at(*b"AP", &[2], false).status, at_status::OK);
        assert_eq!((r.pending.ap, r.active.ap), (2, 0));
        assert_eq!(r.at(*b"AC", &[], true).status, at_status::OK);
        assert_eq!(r.active.ap, 2);
        // Applied at once (0x08), leading zeros accepted.
        assert_eq!(
            r.at(*b"ID", &[0x00, 0x00, 0x12, 0x34], true).status,
            at_status::OK
        );
        assert_eq!(r.active.id, 0x1234);
        r.power_cycle();
        assert_eq!(
            (r.active.ap, r.active.id),
            (0, 0x3332),
            "nothing was written"
        );
        r.at(*b"BD", &[7], true);
        r.at(*b"WR", &[], true);
        r.at(*b"CH", &[0x0F], true);
        r.power_cycle();
        assert_eq!((r.active.bd, r.active.ch), (7, 0x0C));
        assert_eq!(baud_of(r.active.bd), Some(115_200));
        assert_eq!(bd_of(57_600), Some(6));
        assert_eq!(bd_of(12_345), None);
        // RE restores the factory settings (pending, as any set).
        r.at(*b"RE", &[], false);
        assert_eq!(r.pending, XbeeSettings::default());
    }

    #[test]
    fn bad_commands_and_values_are_refused_and_change_nothing() {
        let mut r = XbeeRadio::new(1);
        let before = r.clone();
        assert_eq!(r.at(*b"ZZ", &[], true).status, at_status::INVALID_COMMAND);
        assert_eq!(
            r.at(*b"CH", &[0x0A], true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(
            r.at(*b"CH", &[0x1B], true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(
            r.at(*b"AP", &[3], true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(
            r.at(*b"ID", &[1, 0, 0], true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(
            r.at(*b"BD", &[0; 9], true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(r.at(*b"SH", &[1], true).status, at_status::ERROR);
        assert_eq!(
            r.at(*b"NI", &[b'a'; 21], true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(
            r.at(*b"NI", b"bad\n", true).status,
            at_status::INVALID_PARAMETER
        );
        assert_eq!(r, before);
        assert_eq!(r.at(*b"NI", b"robot", true).status, at_status::OK);
        assert_eq!(r.active.ni, "robot");
    }
}
