//! Master controller at the snake's tail (docs/architecture.md#radio-link-and-firmware): XBee radio
//! link in, Eq. 1 gait clock, I2C to the module controllers, dead man, telemetry out.
//!
//! Chip independent: the bus is any `embedded_hal::i2c::I2c`, time is a millisecond counter
//! passed in by the caller, and the UART is bytes in ([`Master::on_radio_bytes`]) and a frame
//! out ([`Master::telemetry_frame`]). The chip shim owns the peripherals and the timers.
//!
//! # I2C transactions (register map: `srs_wire::i2c`)
//!
//! For module `i` at address `0x20 + i`, in this order:
//!
//! 1. only when the module is not yet configured (at start, and after any I2C error on it):
//!    `write(addr, [CONTROL, ENABLE | CLEAR_FAULTS, wd_lo, wd_hi])` — CONTROL (0x03) and
//!    WATCHDOG_MS (0x04) are adjacent, so one write enables the valves and sets the module's
//!    own watchdog. A module that reset (or missed the write) comes back disabled, i.e. vented.
//! 2. every tick: `write(addr, [0x10, a_lo, a_hi, b_lo, b_hi])` — DUTY_A then DUTY_B by
//!    auto-increment, u16 little-endian in 1/10000;
//! 3. every tick: `write_read(addr, [0x14], [4 bytes])` — ANGLE (i16 mrad) then RAW (u16).
//!
//! A failed transaction is counted, marks the module for step 1 on the next tick, and skips
//! that module's remaining steps for this tick; the other modules are still served.
//!
//! # Dead man
//!
//! When no valid command has been applied for [`DEAD_MAN_MS`] (elapsed ≥ 250 ms) — or none
//! ever was — every tick writes duty 0/0 to every module (all chambers vent) and the
//! telemetry reports `vented`. The next valid command re-arms and restarts the gait clock.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]

use core::f64::consts::TAU;

use embedded_hal::i2c::I2c;
use srs_control::{Gait, GaitParams, MAX_PWM_PERIOD_S};
use srs_wire::i2c::{self as map, control};
use srs_wire::payload::{MAX_MODULES, duty_to_q, phase_to_q16, q_to_duty, telemetry_max_len};
use srs_wire::xbee::{UNKNOWN16, frame_type};
use srs_wire::{
    CommandPayload, Decoder, Frame, Mode, ModuleTelemetry, TelemetryPayload, TransmitRequest,
};

/// No valid command for this long vents every chamber
/// (docs/architecture.md#radio-link-and-firmware).
pub const DEAD_MAN_MS: u32 = 250;
/// Fixed fields of a 0x10 Transmit Request before its RF data.
const TX_REQUEST_HEAD: usize = 14;
/// Buffer that always holds [`Master::telemetry_frame`]'s output (8 modules, every byte escaped).
pub const TELEMETRY_FRAME_MAX: usize = Frame::max_wire_len(
    TX_REQUEST_HEAD + telemetry_max_len(MAX_MODULES),
    Mode::Escaped,
);

/// Static configuration of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MasterConfig {
    /// Modules on the bus, `1..=8`, at addresses `0x20..0x20 + modules`.
    pub modules: u8,
    /// 64-bit address of the base station's radio (0 = the network coordinator).
    pub dest64: u64,
    /// Module watchdog written to WATCHDOG_MS: a backstop if the master itself hangs.
    pub module_watchdog_ms: u16,
}

impl Default for MasterConfig {
    fn default() -> Self {
        Self {
            modules: 4,
            dest64: 0,
            module_watchdog_ms: map::WATCHDOG_DEFAULT_MS,
        }
    }
}

/// Counters, saturating. Radio framing errors are in [`Master::decoder_stats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MasterStats {
    /// Commands applied.
    pub commands_applied: u32,
    /// Frames whose RF data is not a valid command for this robot (bad payload, wrong module
    /// count, gait parameters refused by `Gait::new`), dropped.
    pub commands_malformed: u32,
    /// Valid commands not newer than the last applied (duplicates, reordering), dropped.
    pub commands_stale: u32,
    /// Well-formed frames that are not commands to the robot (0x8B, modem status, …).
    pub frames_ignored: u32,
    /// Failed I2C transactions.
    pub i2c_errors: u32,
    /// Times the dead man vented the robot.
    pub dead_man_trips: u32,
    /// Telemetry frames that could not be built.
    pub telemetry_errors: u32,
}

/// What one radio frame meant, owned so the decoder's borrow ends before it is applied.
enum Incoming {
    Command(Result<CommandPayload, ()>),
    Ignored,
}

#[derive(Debug, Clone, Copy, Default)]
struct ModuleState {
    configured: bool,
    duty_a: u16,
    duty_b: u16,
    angle_mrad: i16,
    raw: u16,
}

/// The master controller, generic over its I2C bus.
pub struct Master<I2C> {
    i2c: I2C,
    cfg: MasterConfig,
    decoder: Decoder,
    gait: Option<Gait>,
    cmd_seq: u32,
    last_cmd_ms: u32,
    /// Gait clock: cycles of Eq. 1 accumulated tick by tick (∫ f dt), so a frequency change
    /// keeps the phase continuous; `clock_ms` is the time it was last advanced.
    cycles: f64,
    clock_start_ms: u32,
    clock_ms: u32,
    phase: f64,
    vented: bool,
    modules: [ModuleState; MAX_MODULES],
    telemetry_seq: u32,
    stats: MasterStats,
}

fn bump(c: &mut u32) {
    *c = c.saturating_add(1);
}

/// Wrapping "a is after b" for sequence numbers.
fn newer(a: u32, b: u32) -> bool {
    (a.wrapping_sub(b) as i32) > 0
}

impl<I2C: I2c> Master<I2C> {
    /// A master driving `cfg.modules` modules (clamped to `1..=8`); vented until a command.
    pub fn new(i2c: I2C, cfg: MasterConfig) -> Self {
        let cfg = MasterConfig {
            modules: cfg.modules.clamp(1, map::MAX_MODULES),
            ..cfg
        };
        Self {
            i2c,
            cfg,
            decoder: Decoder::new(Mode::Escaped),
            gait: None,
            cmd_seq: 0,
            last_cmd_ms: 0,
            cycles: 0.0,
            clock_start_ms: 0,
            clock_ms: 0,
            phase: 0.0,
            vented: true,
            modules: [ModuleState::default(); MAX_MODULES],
            telemetry_seq: 0,
            stats: MasterStats::default(),
        }
    }

    /// Gives the bus back (tests call `done()` on the mock).
    pub fn release(self) -> I2C {
        self.i2c
    }

    /// The bus (a host shim hosting emulated modules on it).
    pub fn bus(&self) -> &I2C {
        &self.i2c
    }

    pub fn bus_mut(&mut self) -> &mut I2C {
        &mut self.i2c
    }

    pub fn config(&self) -> &MasterConfig {
        &self.cfg
    }

    pub fn stats(&self) -> &MasterStats {
        &self.stats
    }

    /// Radio framing counters (bad checksum, truncated, garbage, …).
    pub fn decoder_stats(&self) -> &srs_wire::DecoderStats {
        self.decoder.stats()
    }

    /// The gait being run, `None` before the first command.
    pub fn gait(&self) -> Option<&GaitParams> {
        self.gait.as_ref().map(Gait::params)
    }

    /// Sequence number of the last applied command.
    pub fn cmd_seq(&self) -> u32 {
        self.cmd_seq
    }

    /// True while the dead man holds every chamber vented (as of the last tick or command).
    pub fn is_vented(&self) -> bool {
        self.vented
    }

    /// Duties (A, B) last written to module `i`, 1/10000.
    pub fn duties(&self, i: usize) -> Option<(u16, u16)> {
        let m = self.modules.get(i).filter(|_| i < self.n())?;
        Some((m.duty_a, m.duty_b))
    }

    fn n(&self) -> usize {
        usize::from(self.cfg.modules)
    }

    fn expired(&self, now_ms: u32) -> bool {
        self.gait.is_none() || now_ms.wrapping_sub(self.last_cmd_ms) >= DEAD_MAN_MS
    }

    /// Feeds bytes from the radio UART (API mode 2). Every command that arrives valid is applied
    /// at `now_ms`; anything else is counted and leaves the running gait untouched.
    pub fn on_radio_bytes(&mut self, bytes: &[u8], now_ms: u32) {
        let mut input = bytes;
        loop {
            let incoming = match self.decoder.feed(&mut input) {
                None => break,
                Some(frame) => classify(&frame),
            };
            match incoming {
                Incoming::Ignored => bump(&mut self.stats.frames_ignored),
                Incoming::Command(Err(())) => bump(&mut self.stats.commands_malformed),
                Incoming::Command(Ok(cmd)) => self.apply(&cmd, now_ms),
            }
        }
    }

    fn apply(&mut self, cmd: &CommandPayload, now_ms: u32) {
        if cmd.n_modules() != self.n() {
            bump(&mut self.stats.commands_malformed);
            return;
        }
        let expired = self.expired(now_ms);
        // After the dead man (or at start) any sequence number is accepted: the base station
        // may have restarted and begun again from 0.
        if !expired && !newer(cmd.seq, self.cmd_seq) {
            bump(&mut self.stats.commands_stale);
            return;
        }
        let mut params = GaitParams {
            frequency_hz: cmd.frequency,
            phase_delay_rad: cmd.phase_delay,
            steering_offset: cmd.phi,
            modules: cmd.n_modules(),
            duty_pos: [0.0; MAX_MODULES],
            duty_neg: [0.0; MAX_MODULES],
            // The modules' valve PWM runs at ≤ 60 Hz on their own timers; the gait only
            // decides the duties.
            pwm_period_s: MAX_PWM_PERIOD_S,
            enabled: cmd.enable,
        };
        for (i, m) in cmd.modules.iter().enumerate() {
            params.duty_pos[i] = q_to_duty(m.pos);
            params.duty_neg[i] = q_to_duty(m.neg);
        }
        let Ok(gait) = Gait::new(params) else {
            bump(&mut self.stats.commands_malformed);
            return;
        };
        let was_running = self.gait.as_ref().is_some_and(|g| g.params().enabled);
        if expired || !was_running || !cmd.enable {
            // (Re)start of the gait: Eq. 1 from t = 0, as the ILC's start-up expects.
            self.cycles = 0.0;
            self.clock_start_ms = now_ms;
            self.clock_ms = now_ms;
        }
        self.gait = Some(gait);
        self.cmd_seq = cmd.seq;
        self.last_cmd_ms = now_ms;
        self.vented = false;
        bump(&mut self.stats.commands_applied);
    }

    /// One control period: gait clock, duties to every module, angles back. Call at the control
    /// rate (e.g. 60 Hz) with a monotonic (wrapping) millisecond clock.
    pub fn tick(&mut self, now_ms: u32) {
        let expired = self.expired(now_ms);
        if expired && !self.vented {
            bump(&mut self.stats.dead_man_trips);
        }
        self.vented = expired;
        let out = match (&self.gait, expired) {
            (Some(gait), false) => {
                let dt = f64::from(now_ms.wrapping_sub(self.clock_ms)) / 1000.0;
                self.cycles += f64::from(gait.params().frequency_hz) * dt;
                self.clock_ms = now_ms;
                let pwm_time = f64::from(now_ms.wrapping_sub(self.clock_start_ms)) / 1000.0;
                Some(gait.valve_states_at(self.cycles, pwm_time))
            }
            _ => None,
        };
        if let Some(o) = &out {
            self.phase = o.phase;
        }
        for i in 0..self.n() {
            let (a, b) = match &out {
                Some(o) => o
                    .drive
                    .get(i)
                    .map_or((0, 0), |d| (duty_to_q(d.duty_a), duty_to_q(d.duty_b))),
                None => (0, 0),
            };
            self.serve_module(i, a, b);
        }
    }

    fn serve_module(&mut self, i: usize, duty_a: u16, duty_b: u16) {
        let Some(addr) = u8::try_from(i).ok().and_then(map::module_address) else {
            return;
        };
        let m = &mut self.modules[i];
        if !m.configured {
            let [wl, wh] = self.cfg.module_watchdog_ms.to_le_bytes();
            let init = [
                map::CONTROL.addr,
                control::ENABLE | control::CLEAR_FAULTS,
                wl,
                wh,
            ];
            if self.i2c.write(addr, &init).is_err() {
                bump(&mut self.stats.i2c_errors);
                return;
            }
            m.configured = true;
        }
        let [al, ah] = duty_a.to_le_bytes();
        let [bl, bh] = duty_b.to_le_bytes();
        if self
            .i2c
            .write(addr, &[map::DUTY_A.addr, al, ah, bl, bh])
            .is_err()
        {
            bump(&mut self.stats.i2c_errors);
            m.configured = false;
            return;
        }
        m.duty_a = duty_a;
        m.duty_b = duty_b;
        let mut rx = [0u8; 4];
        if self
            .i2c
            .write_read(addr, &[map::ANGLE.addr], &mut rx)
            .is_err()
        {
            bump(&mut self.stats.i2c_errors);
            m.configured = false;
            return;
        }
        m.angle_mrad = i16::from_le_bytes([rx[0], rx[1]]);
        m.raw = u16::from_le_bytes([rx[2], rx[3]]);
    }

    /// The telemetry payload for `now_ms` (advances the telemetry sequence number).
    pub fn telemetry(&mut self, now_ms: u32) -> TelemetryPayload {
        let mut t = TelemetryPayload {
            seq: self.telemetry_seq,
            cmd_seq: self.cmd_seq,
            robot_time_ms: now_ms,
            gait_phase: phase_to_q16((self.phase * TAU) as f32),
            vented: self.vented || self.expired(now_ms),
            modules: srs_wire::heapless::Vec::new(),
        };
        self.telemetry_seq = self.telemetry_seq.wrapping_add(1);
        for m in &self.modules[..self.n()] {
            // Capacity is MAX_MODULES and n ≤ MAX_MODULES: cannot fail.
            let _ = t.modules.push(ModuleTelemetry {
                angle_mrad: m.angle_mrad,
                raw: m.raw,
                duty_a: m.duty_a,
                duty_b: m.duty_b,
            });
        }
        t
    }

    /// Writes a 0x10 Transmit Request (API mode 2) carrying the telemetry for `now_ms` into
    /// `buf`, returns its length; 0 (counted) when `buf` is too small — size it with
    /// [`TELEMETRY_FRAME_MAX`]. Frame id 0: no Transmit Status back, to save airtime.
    pub fn telemetry_frame(&mut self, buf: &mut [u8], now_ms: u32) -> usize {
        let t = self.telemetry(now_ms);
        let mut rf = [0u8; telemetry_max_len(MAX_MODULES)];
        let Ok(n) = t.encode(&mut rf) else {
            bump(&mut self.stats.telemetry_errors);
            return 0;
        };
        let frame = Frame::TransmitRequest(TransmitRequest {
            frame_id: 0,
            dest64: self.cfg.dest64,
            dest16: UNKNOWN16,
            radius: 0,
            options: 0,
            data: &rf[..n],
        });
        match frame.encode(Mode::Escaped, buf) {
            Ok(len) => len,
            Err(_) => {
                bump(&mut self.stats.telemetry_errors);
                0
            }
        }
    }
}

/// Commands come as the robot's radio delivers them (0x90, or 0x81 on 802.15.4), or as the base
/// station sent them (0x10) when the UART is wired straight to it (a bench cable or the
/// firmware-in-the-loop pty, with no radios in between).
fn classify(frame: &Frame<'_>) -> Incoming {
    match frame.frame_type() {
        frame_type::RECEIVE_PACKET | frame_type::RX16 | frame_type::TRANSMIT_REQUEST => {
            match frame.rf_data() {
                Some(data) => Incoming::Command(CommandPayload::decode(data).map_err(|_| ())),
                None => Incoming::Command(Err(())),
            }
        }
        _ => Incoming::Ignored,
    }
}
