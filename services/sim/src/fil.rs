//! Firmware in the loop (docs/architecture.md#radio-link-and-firmware): the robot's own master and
//! module firmware run on the host against the simulated physics.
//!
//! ```text
//!  base station ── UART bytes ──▶ Line ──▶ Master ── I2C ──▶ Module ×n ── PWM duties ──▶ Sim
//!               ◀── UART bytes ── Line ◀── telemetry frame        ▲ Hall counts ◀────────┘
//! ```
//!
//! The firmware crates are the ones flashed on the robot, unchanged: [`ModuleBus`] is an
//! `embedded_hal::i2c::I2c` that routes each transaction to the addressed module's register
//! file, [`SimPwm`] is the `SetDutyCycle` channel whose duty the simulated valves follow, and
//! the sim's Hall readings are the modules' ADC samples. Each direction of the UART is a
//! [`Line`] paced at the baud rate (8N1: ten bit times per byte), because a pseudo-terminal
//! passes bytes at any speed and the link budget is part of what is being tested.
//!
//! Pure and deterministic (no I/O, no clock): the `srs-sim --fil-link` shell moves the bytes
//! between a pseudo-terminal and [`FilRobot::receive`] / [`FilRobot::take_outgoing`].

use std::collections::VecDeque;

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use embedded_hal::pwm::{self, SetDutyCycle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srs_firmware_master::{Master, MasterConfig, MasterStats, TELEMETRY_FRAME_MAX};
use srs_firmware_module::{Calibration, Module};
use srs_wire::DecoderStats;
use srs_wire::i2c as map;
use srs_wire::payload::DUTY_SCALE;

use crate::{Sim, SimError};

/// Bytes a UART receive ring holds before it overruns (the chip's DMA ring).
const UART_RING: usize = 1024;

/// How the emulated robot runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilConfig {
    /// Line rate of the UART both ways [bit/s], 8N1.
    pub baud: u32,
    /// Master control rate: gait clock, I2C to every module [Hz].
    pub tick_hz: f64,
    /// Modules' Hall ADC rate [Hz].
    pub sample_hz: f64,
    /// Telemetry frames to the base station [Hz].
    pub telemetry_hz: f64,
    /// 64-bit address of the base station's radio in the telemetry frames.
    pub dest64: u64,
    /// The modules' own watchdog, set by the master at start-up [ms].
    pub module_watchdog_ms: u16,
}

impl Default for FilConfig {
    fn default() -> Self {
        Self {
            baud: 115_200,
            tick_hz: 100.0,
            sample_hz: 500.0,
            telemetry_hz: 60.0,
            dest64: 0,
            module_watchdog_ms: map::WATCHDOG_DEFAULT_MS,
        }
    }
}

/// Why a [`FilConfig`] or an emulated robot was refused.
#[derive(Debug, thiserror::Error)]
pub enum FilError {
    #[error("{name} = {value}: {why}")]
    Config {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("the firmware drives at most {max} modules, the sim has {have}")]
    Modules { have: usize, max: usize },
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl FilConfig {
    pub fn validate(&self) -> Result<(), FilError> {
        let check = |name, value: f64, ok: bool, why| {
            if ok {
                Ok(())
            } else {
                Err(FilError::Config { name, value, why })
            }
        };
        let b = f64::from(self.baud);
        check(
            "baud",
            b,
            (300.0..=4_000_000.0).contains(&b),
            "must be in [300, 4 M]",
        )?;
        for (name, v) in [
            ("tick_hz", self.tick_hz),
            ("sample_hz", self.sample_hz),
            ("telemetry_hz", self.telemetry_hz),
        ] {
            check(
                name,
                v,
                v.is_finite() && v > 0.0 && v <= 1000.0,
                "must be in (0, 1000] Hz",
            )?;
        }
        Ok(())
    }
}

/// A valve PWM channel: holds the duty the module firmware set, in timer counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimPwm {
    duty: u16,
}

impl SimPwm {
    /// Timer counts of a full period (the module scales its 1/10000 duties to this).
    pub const MAX: u16 = DUTY_SCALE;

    /// Duty as a fraction of the PWM period.
    pub fn fraction(&self) -> f32 {
        f32::from(self.duty) / f32::from(Self::MAX)
    }
}

impl pwm::ErrorType for SimPwm {
    type Error = core::convert::Infallible;
}

impl SetDutyCycle for SimPwm {
    fn max_duty_cycle(&self) -> u16 {
        Self::MAX
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        self.duty = duty.min(Self::MAX);
        Ok(())
    }
}

/// The modules on the master's I2C bus: addresses `0x20 + i`, register auto-increment.
pub struct ModuleBus {
    modules: Vec<Module<SimPwm, SimPwm>>,
    now_ms: u32,
    /// Transactions to an address no module answers (NACK).
    pub nacks: u64,
}

impl ModuleBus {
    pub fn modules(&self) -> &[Module<SimPwm, SimPwm>] {
        &self.modules
    }
}

impl ErrorType for ModuleBus {
    type Error = ErrorKind;
}

impl I2c for ModuleBus {
    fn transaction(&mut self, address: u8, ops: &mut [Operation<'_>]) -> Result<(), ErrorKind> {
        let Some(m) = address
            .checked_sub(0x20)
            .and_then(|i| self.modules.get_mut(usize::from(i)))
        else {
            self.nacks += 1;
            return Err(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address));
        };
        // The register pointer: set by a write's first byte, advanced by every byte moved.
        let mut reg: u8 = 0;
        for op in ops {
            match op {
                Operation::Write(bytes) => {
                    if let Some((&r, data)) = bytes.split_first() {
                        m.i2c_write(r, data, self.now_ms);
                        reg = r.wrapping_add(data.len() as u8);
                    }
                }
                Operation::Read(buf) => {
                    m.i2c_read(reg, buf);
                    reg = reg.wrapping_add(buf.len() as u8);
                }
            }
        }
        Ok(())
    }
}

/// One direction of the serial line: a receive ring, drained at the baud rate.
#[derive(Debug, Clone)]
pub struct Line {
    queue: VecDeque<u8>,
    bytes_per_s: f64,
    credit: f64,
    /// Bytes dropped because the ring was full (UART overrun).
    pub overruns: u64,
    /// Bytes passed.
    pub passed: u64,
    /// Bytes still to be corrupted by line noise (see [`FilRobot::inject_noise`]).
    noise_left: usize,
    /// Bytes corrupted so far.
    pub corrupted: u64,
}

impl Line {
    /// A line at `baud` bit/s, 8N1.
    pub fn new(baud: u32) -> Self {
        Self {
            queue: VecDeque::with_capacity(UART_RING),
            bytes_per_s: f64::from(baud) / 10.0,
            credit: 0.0,
            overruns: 0,
            passed: 0,
            noise_left: 0,
            corrupted: 0,
        }
    }

    /// Queues bytes for the line; what does not fit in the ring is dropped and counted.
    pub fn push(&mut self, bytes: &[u8]) {
        let room = UART_RING - self.queue.len();
        let (fit, lost) = bytes.split_at(bytes.len().min(room));
        self.queue.extend(fit);
        self.overruns += lost.len() as u64;
    }

    /// Bytes waiting.
    pub fn backlog(&self) -> usize {
        self.queue.len()
    }

    /// Lets `dt` seconds of line time pass: appends the bytes that crossed to `out`.
    fn advance(&mut self, dt: f64, noise: &mut ChaCha8Rng, out: &mut Vec<u8>) {
        self.credit += dt * self.bytes_per_s;
        while self.credit >= 1.0 {
            let Some(mut b) = self.queue.pop_front() else {
                break;
            };
            self.credit -= 1.0;
            if self.noise_left > 0 {
                self.noise_left -= 1;
                // A noise burst hits a byte in four with one flipped bit: most frames in the
                // burst fail their checksum, some bytes land on a delimiter or an escape.
                if noise.random_ratio(1, 4) {
                    b ^= 1 << noise.random_range(0..8u8);
                    self.corrupted += 1;
                }
            }
            self.passed += 1;
            out.push(b);
        }
        if self.queue.is_empty() {
            // An idle line does not save up bit times.
            self.credit = self.credit.min(1.0);
        }
    }
}

/// A change of the robot's valves as a whole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ValveEvent {
    /// Every chamber of every module vents (dead man, or never commanded).
    Vented {
        /// Sim time since the master last applied a valid command [s] (∞: never).
        since_last_command_s: f64,
    },
    /// At least one chamber is driven again.
    Driven,
}

/// The robot with its firmware, on the simulated physics.
pub struct FilRobot {
    sim: Sim,
    master: Master<ModuleBus>,
    cfg: FilConfig,
    to_robot: Line,
    to_station: Line,
    rx_buf: Vec<u8>,
    outgoing: Vec<u8>,
    frame: [u8; TELEMETRY_FRAME_MAX],
    next_tick: f64,
    next_sample: f64,
    next_telemetry: f64,
    commands_applied: u32,
    last_command_t: f64,
    vented: bool,
    noise: ChaCha8Rng,
}

fn ms(t: f64) -> u32 {
    // Wrapping millisecond counter, as on the chip.
    ((t * 1000.0) as u64 & u64::from(u32::MAX)) as u32
}

impl FilRobot {
    /// The firmware of `sim.modules()` modules, each with the sim's Hall calibration as its
    /// stored one; vented until the first command.
    pub fn new(sim: Sim, cfg: FilConfig) -> Result<Self, FilError> {
        cfg.validate()?;
        let n = sim.modules();
        if n > usize::from(map::MAX_MODULES) {
            return Err(FilError::Modules {
                have: n,
                max: map::MAX_MODULES.into(),
            });
        }
        let cal = Calibration::symmetric(*sim.calibration());
        let modules = (0..n)
            .map(|_| Module::new(SimPwm::default(), SimPwm::default(), cal))
            .collect();
        let bus = ModuleBus {
            modules,
            now_ms: ms(sim.time()),
            nacks: 0,
        };
        let master = Master::new(
            bus,
            MasterConfig {
                modules: n as u8,
                dest64: cfg.dest64,
                module_watchdog_ms: cfg.module_watchdog_ms,
            },
        );
        let t = sim.time();
        let mut robot = Self {
            sim,
            master,
            cfg,
            to_robot: Line::new(cfg.baud),
            to_station: Line::new(cfg.baud),
            rx_buf: Vec::with_capacity(256),
            outgoing: Vec::with_capacity(UART_RING),
            frame: [0; TELEMETRY_FRAME_MAX],
            next_tick: t,
            next_sample: t,
            next_telemetry: t,
            commands_applied: 0,
            last_command_t: f64::NEG_INFINITY,
            vented: true,
            noise: ChaCha8Rng::seed_from_u64(0x5EED),
        };
        robot.drive_valves()?;
        Ok(robot)
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    pub fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    pub fn master(&self) -> &Master<ModuleBus> {
        &self.master
    }

    pub fn master_stats(&self) -> &MasterStats {
        self.master.stats()
    }

    /// The master's radio framing counters.
    pub fn decoder_stats(&self) -> &DecoderStats {
        self.master.decoder_stats()
    }

    /// Line towards the robot (commands) and towards the base station (telemetry).
    pub fn lines(&self) -> (&Line, &Line) {
        (&self.to_robot, &self.to_station)
    }

    /// True while every chamber vents.
    pub fn is_vented(&self) -> bool {
        self.vented
    }

    /// Sim time the master last applied a valid command.
    pub fn last_command_time(&self) -> Option<f64> {
        self.last_command_t
            .is_finite()
            .then_some(self.last_command_t)
    }

    /// Bytes from the base station's serial port, as they arrive (at any speed): they reach the
    /// master at the baud rate.
    pub fn receive(&mut self, bytes: &[u8]) {
        self.to_robot.push(bytes);
    }

    /// Moves the bytes that have left the robot's UART so far into `out`.
    pub fn take_outgoing(&mut self, out: &mut Vec<u8>) {
        out.append(&mut self.outgoing);
    }

    /// A burst of line noise: over the next `bytes` bytes crossing each direction, one in four
    /// (on average) arrives with a flipped bit.
    pub fn inject_noise(&mut self, bytes: usize) {
        self.to_robot.noise_left += bytes;
        self.to_station.noise_left += bytes;
    }

    /// Drops whatever is queued on both lines (the cable was pulled).
    pub fn cut_line(&mut self) {
        self.to_robot.queue.clear();
        self.to_station.queue.clear();
        self.outgoing.clear();
    }

    /// One step of `dt` seconds: UART bytes, module ADC samples, the master's tick and
    /// telemetry, whichever are due, then the physics under the modules' PWM outputs.
    pub fn step(&mut self, dt: f64) -> Result<Option<ValveEvent>, SimError> {
        let t = self.sim.time();
        let now = ms(t);
        self.master.bus_mut().now_ms = now;

        let mut rx = std::mem::take(&mut self.rx_buf);
        self.to_robot.advance(dt, &mut self.noise, &mut rx);
        if !rx.is_empty() {
            self.master.on_radio_bytes(&rx, now);
            rx.clear();
        }
        self.rx_buf = rx;
        let applied = self.master.stats().commands_applied;
        if applied != self.commands_applied {
            self.commands_applied = applied;
            self.last_command_t = t;
        }

        let eps = 1e-9;
        if t + eps >= self.next_sample {
            self.next_sample += 1.0 / self.cfg.sample_hz;
            let sample = self.sim.sample_sensors();
            let bus = self.master.bus_mut();
            for (m, &raw) in bus.modules.iter_mut().zip(sample.raw.iter()) {
                m.sample(raw, now);
            }
        }
        if t + eps >= self.next_tick {
            self.next_tick += 1.0 / self.cfg.tick_hz;
            self.master.tick(now);
            // The modules' main loops run right after the bus writes land.
            for m in &mut self.master.bus_mut().modules {
                m.poll(now);
            }
        }
        if t + eps >= self.next_telemetry {
            self.next_telemetry += 1.0 / self.cfg.telemetry_hz;
            let n = self.master.telemetry_frame(&mut self.frame, now);
            // A frame that does not fit the transmit ring is dropped whole, as the chip's
            // driver would (never half a frame on the air).
            if n > 0 && self.to_station.backlog() + n <= UART_RING {
                self.to_station.push(&self.frame[..n]);
            } else if n > 0 {
                self.to_station.overruns += n as u64;
            }
        }
        self.to_station
            .advance(dt, &mut self.noise, &mut self.outgoing);

        let event = self.drive_valves()?;
        self.sim.step(dt)?;
        Ok(event)
    }

    /// Hands the PWM outputs to the simulated valves; reports a change of the vented state.
    fn drive_valves(&mut self) -> Result<Option<ValveEvent>, SimError> {
        let mut duties = [(0.0f32, 0.0f32); crate::MAX_MODULES];
        let modules = self.master.bus().modules();
        for (d, m) in duties.iter_mut().zip(modules) {
            let (a, b) = m.pwm();
            *d = (a.fraction(), b.fraction());
        }
        let n = modules.len();
        self.sim.set_valve_duties(&duties[..n])?;
        let vented = duties[..n].iter().all(|&(a, b)| a == 0.0 && b == 0.0);
        if vented == self.vented {
            return Ok(None);
        }
        self.vented = vented;
        Ok(Some(if vented {
            ValveEvent::Vented {
                since_last_command_s: self.sim.time() - self.last_command_t,
            }
        } else {
            ValveEvent::Driven
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SimParams;
    use srs_wire::payload::duty_to_q;
    use srs_wire::xbee::UNKNOWN16;
    use srs_wire::{
        CommandPayload, Decoder, Frame, Mode, ModuleDuty, TelemetryPayload, TransmitRequest,
    };

    fn robot(baud: u32) -> FilRobot {
        let sim = Sim::new(SimParams::default(), 3).unwrap();
        FilRobot::new(
            sim,
            FilConfig {
                baud,
                ..FilConfig::default()
            },
        )
        .unwrap()
    }

    fn command(seq: u32, enable: bool) -> Vec<u8> {
        let mut cmd = CommandPayload {
            seq,
            frequency: 1.0,
            phase_delay: core::f32::consts::FRAC_PI_2,
            phi: 0.0,
            enable,
            modules: srs_wire::heapless::Vec::new(),
        };
        for _ in 0..4 {
            cmd.modules
                .push(ModuleDuty {
                    pos: duty_to_q(1.0),
                    neg: duty_to_q(1.0),
                })
                .unwrap();
        }
        let mut rf = [0u8; 100];
        let n = cmd.encode(&mut rf).unwrap();
        let mut out = [0u8; 256];
        let len = Frame::TransmitRequest(TransmitRequest {
            frame_id: 1,
            dest64: 0xFFFF,
            dest16: UNKNOWN16,
            radius: 0,
            options: 0,
            data: &rf[..n],
        })
        .encode(Mode::Escaped, &mut out)
        .unwrap();
        out[..len].to_vec()
    }

    /// Runs `secs` of sim time sending a command every `cmd_every_s` (none if `None`).
    fn run(
        r: &mut FilRobot,
        secs: f64,
        cmd_every_s: Option<f64>,
        seq: &mut u32,
        out: &mut Vec<u8>,
        events: &mut Vec<(f64, ValveEvent)>,
    ) {
        let end = r.sim().time() + secs;
        let mut next = r.sim().time();
        while r.sim().time() < end {
            if let Some(p) = cmd_every_s
                && r.sim().time() >= next
            {
                next += p;
                *seq += 1;
                r.receive(&command(*seq, true));
            }
            if let Some(e) = r.step(0.001).unwrap() {
                events.push((r.sim().time(), e));
            }
            r.take_outgoing(out);
        }
    }

    #[test]
    fn commands_drive_the_valves_and_telemetry_comes_back() {
        let mut r = robot(115_200);
        let (mut seq, mut out, mut ev) = (0, Vec::new(), Vec::new());
        run(&mut r, 3.0, Some(1.0 / 30.0), &mut seq, &mut out, &mut ev);
        assert!(!r.is_vented());
        assert!(r.master_stats().commands_applied > 80);
        assert_eq!(r.decoder_stats().dropped(), 0);
        assert!(matches!(ev.first(), Some((_, ValveEvent::Driven))));
        // The snake bends: the sim's modules follow the firmware's PWM.
        let amp = r.sim().bend_angles()[..4]
            .iter()
            .fold(0.0f64, |m, a| m.max(a.abs()));
        assert!(amp > 0.2, "bend {amp}");
        // Telemetry frames at 60 Hz, every one decodable, with angles near the sim's.
        let mut dec = Decoder::new(Mode::Escaped);
        let mut input = out.as_slice();
        let mut frames = 0;
        let mut last = None;
        while let Some(f) = dec.feed(&mut input) {
            let t = TelemetryPayload::decode(f.rf_data().unwrap()).unwrap();
            frames += 1;
            last = Some(t);
        }
        assert!((170..=181).contains(&frames), "{frames} frames in 3 s");
        assert_eq!(dec.stats().dropped(), 0);
        let last = last.unwrap();
        assert_eq!(last.cmd_seq, seq);
        assert!(!last.vented);
        for (m, truth) in last.modules.iter().zip(r.sim().bend_angles()) {
            // Telemetry is up to a frame (plus line time) old; the bend moves ~5 rad/s at most.
            assert!((f64::from(m.angle_mrad) / 1000.0 - truth).abs() < 0.15);
        }
    }

    #[test]
    fn the_dead_man_vents_within_one_tick_of_250_ms() {
        let mut r = robot(115_200);
        let (mut seq, mut out, mut ev) = (0, Vec::new(), Vec::new());
        run(&mut r, 2.0, Some(1.0 / 30.0), &mut seq, &mut out, &mut ev);
        ev.clear();
        run(&mut r, 1.0, None, &mut seq, &mut out, &mut ev);
        let [
            (
                _,
                ValveEvent::Vented {
                    since_last_command_s,
                },
            ),
        ] = ev[..]
        else {
            panic!("{ev:?}");
        };
        assert!(
            (0.250..=0.260 + 1e-6).contains(&since_last_command_s),
            "{since_last_command_s}"
        );
        assert!(r.is_vented());
        assert_eq!(r.master_stats().dead_man_trips, 1);
        // Every chamber empties.
        let p = r.sim().pressures_kpa();
        assert!(p[..4].iter().all(|&(a, b)| a < 1.0 && b < 1.0), "{p:?}");
        // And the next command re-arms.
        run(&mut r, 0.5, Some(1.0 / 30.0), &mut seq, &mut out, &mut ev);
        assert!(matches!(ev.last(), Some((_, ValveEvent::Driven))));
    }

    #[test]
    fn the_line_is_paced_at_the_baud_rate() {
        // 9600 baud: 960 bytes/s. A burst of 96 commands' worth of bytes takes its line time.
        let mut r = robot(9600);
        let burst: Vec<u8> = (1..=20).flat_map(|s| command(s, true)).collect();
        r.receive(&burst);
        let mut t = 0.0;
        while r.lines().0.backlog() > 0 {
            r.step(0.001).unwrap();
            t += 0.001;
        }
        let expect = burst.len() as f64 / 960.0;
        assert!(
            (t - expect).abs() < 0.003,
            "{t} s for {} bytes",
            burst.len()
        );
        // More than the ring holds overruns, counted, never blocks.
        let mut r = robot(9600);
        r.receive(&vec![0u8; UART_RING + 10]);
        assert_eq!(r.lines().0.overruns, 10);
    }

    #[test]
    fn line_noise_costs_frames_not_the_link() {
        let mut r = robot(115_200);
        let (mut seq, mut out, mut ev) = (0, Vec::new(), Vec::new());
        run(&mut r, 1.0, Some(1.0 / 30.0), &mut seq, &mut out, &mut ev);
        let before = *r.decoder_stats();
        r.inject_noise(200);
        run(&mut r, 2.0, Some(1.0 / 30.0), &mut seq, &mut out, &mut ev);
        let after = *r.decoder_stats();
        assert!(after.dropped() > before.dropped(), "{after:?}");
        assert!(after.frames_ok > before.frames_ok + 30, "{after:?}");
        for line in [r.lines().0, r.lines().1] {
            assert!((25..=80).contains(&line.corrupted), "{}", line.corrupted);
        }
        // The burst (≈ 20 ms per direction) is far shorter than the dead man.
        assert_eq!(r.master_stats().dead_man_trips, 0);
        assert!(!r.is_vented());
    }

    #[test]
    fn external_duties_are_checked_and_replace_the_internal_dead_man() {
        let mut sim = Sim::new(SimParams::default(), 1).unwrap();
        assert!(matches!(
            sim.set_valve_duties(&[(0.5, 0.5); 3]),
            Err(SimError::ModuleMismatch { got: 3, have: 4 })
        ));
        let mut bad = [(1.0, 0.0); 4];
        bad[2] = (f32::NAN, 0.0);
        assert!(matches!(
            sim.set_valve_duties(&bad),
            Err(SimError::Duty { module: 2, .. })
        ));
        // Chamber A held open for a second with no gait command: the firmware owns the dead
        // man, so the sim keeps filling and bends every module positive.
        sim.set_valve_duties(&[(1.0, 0.0); 4]).unwrap();
        sim.advance(1.0, 0.001).unwrap();
        assert!(!sim.deadman_tripped());
        assert!(
            sim.bend_angles()[..4].iter().all(|&a| a > 0.3),
            "{:?}",
            sim.bend_angles()
        );
    }

    #[test]
    fn a_bus_address_without_a_module_is_a_nack() {
        let mut r = robot(115_200);
        let bus = r.master.bus_mut();
        assert!(bus.write(0x30, &[0x10, 0, 0]).is_err());
        assert_eq!(bus.nacks, 1);
        // A read from a real module auto-increments from the pointer the write set.
        let mut who = [0u8; 2];
        bus.write_read(0x20, &[map::WHO_AM_I.addr], &mut who)
            .unwrap();
        assert_eq!(who[0], map::WHO_AM_I_VALUE);
    }
}
