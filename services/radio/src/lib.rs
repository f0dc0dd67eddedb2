//! The radio link (docs/architecture.md#radio-link-and-firmware), without the serial port: gait
//! commands become XBee Transmit Requests carrying a versioned postcard payload, and bytes from the
//! radio become telemetry messages with link quality (RSSI, loss by sequence, command round trip).
//! Malformed, truncated, out-of-order and duplicate frames are counted and dropped.
//!
//! Telemetry arrives as 0x90 Receive Packets (ZigBee/DigiMesh radios) or 0x81 RX16 (legacy
//! 802.15.4, which also reports RSSI); a direct wired UART to the master, without radios, sends
//! 0x10 Transmit Requests, which are accepted too.

use srs_msgs::{GaitCommand, MAX_MODULES, Telemetry};
use srs_wire::payload::{duty_to_q, mrad_to_angle, q_to_duty, q16_to_phase};
use srs_wire::{
    Budget, CommandPayload, Decoder, DecoderStats, Frame, Mode, ModuleDuty, TelemetryPayload,
    TransmitRequest, link_budget,
};
use std::collections::VecDeque;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadioConfig {
    pub mode: Mode,
    /// 64-bit address of the robot's radio (0xFFFF for broadcast).
    pub dest64: u64,
    pub baud: u32,
    pub modules: usize,
    /// The robot's telemetry rate, Hz (for the link budget).
    pub telemetry_hz: f32,
    /// Commands sent per second.
    pub command_hz: f32,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RadioError {
    #[error(
        "link budget: {required} bit/s needed at {telemetry} Hz telemetry and {command} Hz commands for {modules} modules, but {baud} baud carries {available} bit/s ({util:.0} % of the line); raise the baud rate (115200 carries 60 Hz) or lower the rates"
    )]
    Budget {
        required: u32,
        available: u32,
        baud: u32,
        telemetry: f32,
        command: f32,
        modules: usize,
        util: f32,
    },
    #[error("command for {got} modules, the link is configured for {expected}")]
    Modules { got: usize, expected: usize },
    #[error("encoding a command: {0}")]
    Encode(String),
}

/// Counters of the link, besides the frame decoder's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub commands_sent: u64,
    pub telemetry_ok: u64,
    /// Telemetry sequence numbers skipped.
    pub telemetry_lost: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    /// Frames that parsed but did not carry a valid telemetry payload.
    pub bad_payload: u64,
    /// Frames of other kinds (transmit status, modem status, …).
    pub other_frames: u64,
}

pub struct RadioLink {
    cfg: RadioConfig,
    budget: Budget,
    decoder: Decoder,
    seq: u32,
    /// Send times of recent commands, for the round trip when the robot echoes their seq.
    sent: VecDeque<(u32, u64)>,
    last_tel_seq: Option<u32>,
    /// (arrival ns, lost before it) over the last second, for the loss ratio.
    window: VecDeque<(u64, u64)>,
    rssi_dbm: f32,
    rtt_ns: u64,
    last_echo: u32,
    stats: LinkStats,
}

impl RadioLink {
    /// Refuses a configuration the line cannot carry.
    pub fn new(cfg: RadioConfig) -> Result<Self, RadioError> {
        let budget = link_budget(cfg.baud, cfg.telemetry_hz, cfg.command_hz, cfg.modules);
        if !budget.fits {
            return Err(RadioError::Budget {
                required: budget.required_bps,
                available: budget.available_bps,
                baud: cfg.baud,
                telemetry: cfg.telemetry_hz,
                command: cfg.command_hz,
                modules: cfg.modules,
                util: budget.utilisation * 100.0,
            });
        }
        Ok(Self {
            cfg,
            budget,
            decoder: Decoder::new(cfg.mode),
            seq: 0,
            sent: VecDeque::new(),
            last_tel_seq: None,
            window: VecDeque::new(),
            rssi_dbm: 0.0,
            rtt_ns: 0,
            last_echo: 0,
            stats: LinkStats::default(),
        })
    }

    pub fn budget(&self) -> &Budget {
        &self.budget
    }
    pub fn stats(&self) -> LinkStats {
        self.stats
    }
    pub fn decoder_stats(&self) -> &DecoderStats {
        self.decoder.stats()
    }

    /// The wire bytes of one command frame into `out`; returns the length.
    pub fn encode_command(
        &mut self,
        c: &GaitCommand,
        now_ns: u64,
        out: &mut [u8],
    ) -> Result<usize, RadioError> {
        let n = c.n_modules as usize;
        if n != self.cfg.modules || n > MAX_MODULES {
            return Err(RadioError::Modules {
                got: n,
                expected: self.cfg.modules,
            });
        }
        self.seq = self.seq.wrapping_add(1);
        let mut p = CommandPayload {
            seq: self.seq,
            frequency: c.frequency as f32,
            phase_delay: c.phase_delay as f32,
            phi: c.phi as f32,
            enable: c.enable != 0,
            modules: Default::default(),
        };
        for i in 0..n {
            let d = ModuleDuty {
                pos: duty_to_q(c.duty_pos[i] as f32),
                neg: duty_to_q(c.duty_neg[i] as f32),
            };
            p.modules
                .push(d)
                .map_err(|_| RadioError::Encode("too many modules".into()))?;
        }
        let mut payload = [0u8; srs_wire::xbee::MAX_RF_PAYLOAD];
        let len = p
            .encode(&mut payload)
            .map_err(|e| RadioError::Encode(e.to_string()))?;
        let frame = Frame::TransmitRequest(TransmitRequest {
            frame_id: 0,
            dest64: self.cfg.dest64,
            dest16: srs_wire::xbee::UNKNOWN16,
            radius: 0,
            options: 0,
            data: &payload[..len],
        });
        let n = frame
            .encode(self.cfg.mode, out)
            .map_err(|e| RadioError::Encode(e.to_string()))?;
        self.sent.push_back((self.seq, now_ns));
        while self.sent.len() > 64 {
            self.sent.pop_front();
        }
        self.stats.commands_sent += 1;
        Ok(n)
    }

    /// Feeds bytes read from the radio; returns the telemetry they completed.
    pub fn on_bytes(&mut self, mut bytes: &[u8], now_ns: u64, snake: u16) -> Vec<Telemetry> {
        let mut out = Vec::new();
        let mut payloads: Vec<(Vec<u8>, Option<f32>)> = Vec::new();
        while !bytes.is_empty() {
            let Some(frame) = self.decoder.feed(&mut bytes) else {
                continue;
            };
            match frame {
                Frame::ReceivePacket(r) => payloads.push((r.data.to_vec(), None)),
                Frame::Rx16(r) => payloads.push((r.data.to_vec(), Some(r.rssi_dbm() as f32))),
                Frame::TransmitRequest(t) => payloads.push((t.data.to_vec(), None)),
                // Commands go out with frame id 0, which asks for no status; one that comes
                // anyway (0x8B for a 0x10, 0x89 for a legacy 0x01) is counted, nothing more.
                Frame::TransmitStatus(_) | Frame::Tx16Status(_) => self.stats.other_frames += 1,
                _ => self.stats.other_frames += 1,
            }
        }
        for (data, rssi) in payloads {
            match TelemetryPayload::decode(&data) {
                Ok(p) => {
                    if let Some(r) = rssi {
                        self.rssi_dbm = r;
                    }
                    if let Some(t) = self.accept(&p, now_ns, snake) {
                        out.push(t);
                    }
                }
                Err(_) => self.stats.bad_payload += 1,
            }
        }
        out
    }

    fn accept(&mut self, p: &TelemetryPayload, now_ns: u64, snake: u16) -> Option<Telemetry> {
        let mut lost = 0;
        if let Some(last) = self.last_tel_seq {
            if p.seq == last {
                self.stats.duplicates += 1;
                return None;
            }
            if p.seq.wrapping_sub(last) > u32::MAX / 2 {
                self.stats.out_of_order += 1;
                return None;
            }
            lost = u64::from(p.seq.wrapping_sub(last) - 1);
        }
        self.last_tel_seq = Some(p.seq);
        self.stats.telemetry_ok += 1;
        self.stats.telemetry_lost += lost;
        self.window.push_back((now_ns, lost));
        while self
            .window
            .front()
            .is_some_and(|(t, _)| now_ns.saturating_sub(*t) > 1_000_000_000)
        {
            self.window.pop_front();
        }
        if p.cmd_seq != self.last_echo {
            self.last_echo = p.cmd_seq;
            if let Some(&(_, sent)) = self.sent.iter().find(|(s, _)| *s == p.cmd_seq) {
                self.rtt_ns = now_ns.saturating_sub(sent);
            }
        }
        let n = p.modules.len().min(MAX_MODULES);
        let mut t = Telemetry::new(snake, n).ok()?;
        for (i, m) in p.modules.iter().take(n).enumerate() {
            t.angle[i] = f64::from(mrad_to_angle(m.angle_mrad));
            t.raw[i] = m.raw;
            t.duty_a[i] = q_to_duty(m.duty_a);
            t.duty_b[i] = q_to_duty(m.duty_b);
        }
        t.gait_phase = f64::from(q16_to_phase(p.gait_phase));
        t.cmd_seq = u64::from(p.cmd_seq);
        t.robot_time_ns = u64::from(p.robot_time_ms) * 1_000_000;
        t.vented = u8::from(p.vented);
        t.link_up = 1;
        t.rssi_dbm = self.rssi_dbm;
        let (got, missed) = (
            self.window.len() as u64,
            self.window.iter().map(|w| w.1).sum::<u64>(),
        );
        t.loss = if got + missed > 0 {
            missed as f32 / (got + missed) as f32
        } else {
            0.0
        };
        t.rtt_ns = self.rtt_ns;
        Some(t)
    }

    /// The telemetry to publish while the link is down.
    pub fn link_down(&self, snake: u16) -> Telemetry {
        let mut t = Telemetry::new(snake, self.cfg.modules).unwrap_or_default();
        t.link_up = 0;
        t.loss = 1.0;
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> RadioConfig {
        RadioConfig {
            mode: Mode::Escaped,
            dest64: 0x0013_A200_4000_0001,
            baud: 115_200,
            modules: 4,
            telemetry_hz: 60.0,
            command_hz: 30.0,
        }
    }

    fn robot_frame(seq: u32, cmd_seq: u32, mode: Mode) -> Vec<u8> {
        let mut p = TelemetryPayload {
            seq,
            cmd_seq,
            robot_time_ms: seq * 16,
            gait_phase: 0x4000,
            vented: false,
            modules: Default::default(),
        };
        for i in 0..4 {
            p.modules
                .push(srs_wire::ModuleTelemetry {
                    angle_mrad: 100 * i as i16,
                    raw: 2048,
                    duty_a: 10_000,
                    duty_b: 0,
                })
                .unwrap();
        }
        let mut data = [0u8; 100];
        let n = p.encode(&mut data).unwrap();
        let f = Frame::ReceivePacket(srs_wire::ReceivePacket {
            src64: 1,
            src16: 0xFFFE,
            options: 1,
            data: &data[..n],
        });
        let mut out = vec![0u8; 256];
        let m = f.encode(mode, &mut out).unwrap();
        out.truncate(m);
        out
    }

    #[test]
    fn budget_refuses_what_the_line_cannot_carry() {
        let e = RadioLink::new(RadioConfig {
            baud: 9600,
            ..cfg()
        })
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("9600 baud") && e.contains("115200"), "{e}");
        assert!(RadioLink::new(cfg()).is_ok());
    }

    #[test]
    fn commands_decode_on_the_robot_side() {
        let mut link = RadioLink::new(cfg()).unwrap();
        let mut c = GaitCommand::new(0, 4).unwrap();
        c.frequency = 1.5;
        c.enable = 1;
        c.duty_pos[..4].fill(0.8);
        let mut buf = [0u8; 256];
        let n = link.encode_command(&c, 10, &mut buf).unwrap();
        let mut d = Decoder::new(Mode::Escaped);
        let mut got = None;
        d.push_slice(&buf[..n], |f| {
            got = f.rf_data().map(|r| CommandPayload::decode(r).unwrap())
        });
        let p = got.expect("a frame");
        assert_eq!(p.seq, 1);
        assert!(p.enable && (p.frequency - 1.5).abs() < 1e-6);
        assert_eq!(p.modules[2].pos, duty_to_q(0.8));
        assert!(
            link.encode_command(&GaitCommand::new(0, 3).unwrap(), 11, &mut buf)
                .is_err()
        );
    }

    #[test]
    fn telemetry_with_loss_duplicates_garbage_and_rtt() {
        let mut link = RadioLink::new(cfg()).unwrap();
        let mut c = GaitCommand::new(0, 4).unwrap();
        c.enable = 1;
        let mut buf = [0u8; 256];
        link.encode_command(&c, 1_000, &mut buf).unwrap();
        let mut bytes = robot_frame(1, 1, Mode::Escaped);
        bytes.extend_from_slice(&[0x13, 0x55, 0x7E, 0x00]); // garbage and a truncated start
        bytes.extend(robot_frame(3, 1, Mode::Escaped)); // seq 2 lost
        bytes.extend(robot_frame(3, 1, Mode::Escaped)); // duplicate
        let t = link.on_bytes(&bytes, 5_000_000, 7);
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].header.snake, 7);
        assert!((t[0].angle[1] - 0.1).abs() < 1e-3);
        assert!((t[0].gait_phase - std::f64::consts::FRAC_PI_2).abs() < 1e-3);
        assert_eq!(t[0].rtt_ns, 5_000_000 - 1_000);
        let s = link.stats();
        assert_eq!((s.telemetry_ok, s.telemetry_lost, s.duplicates), (2, 1, 1));
        assert!(t[1].loss > 0.0);
        assert!(
            link.decoder_stats().dropped() > 0,
            "garbage counted: {:?}",
            link.decoder_stats()
        );
        // Transmit statuses of either kind between telemetry frames are counted, and cost
        // the telemetry nothing.
        let mut bytes = Vec::new();
        let mut buf = [0u8; 32];
        for (seq, f) in [4, 5].into_iter().zip([
            Frame::TransmitStatus(srs_wire::TransmitStatus {
                frame_id: 1,
                dest16: 0xFFFE,
                retries: 0,
                delivery: 0x21,
                discovery: 0,
            }),
            Frame::Tx16Status(srs_wire::Tx16Status {
                frame_id: 1,
                status: srs_wire::Tx16Status::NO_ACK,
            }),
        ]) {
            let n = f.encode(Mode::Escaped, &mut buf).unwrap();
            bytes.extend_from_slice(&buf[..n]);
            bytes.extend(robot_frame(seq, 1, Mode::Escaped));
        }
        let t = link.on_bytes(&bytes, 5_500_000, 7);
        assert_eq!(t.len(), 2, "both telemetry frames around the statuses");
        assert_eq!(link.stats().other_frames, 2);
        assert_eq!(link.stats().bad_payload, 0);
        // Any byte soup is survived.
        let soup: Vec<u8> = (0..5000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        let _ = link.on_bytes(&soup, 6_000_000, 7);
    }
}
