//! Module controller (docs/architecture.md#radio-link-and-firmware): one per snake module — Hall
//! curvature sensor, two solenoid valves, an I2C target at `0x20 + index` implementing the
//! `srs_wire::i2c` register map.
//!
//! Chip independent:
//! * the I2C target side is [`RegisterFile`] (embedded-hal has no target trait): the chip's
//!   I2C interrupt calls [`Module::i2c_write`] / [`Module::i2c_read`] (or the register file
//!   directly, in which case the watchdog sees the write at the next [`Module::poll`]);
//! * the valves are two `embedded_hal::pwm::SetDutyCycle` channels. embedded-hal has no
//!   frequency API, so the PWM frequency is the chip shim's timer configuration and must be
//!   ≤ 60 Hz (the valves resolve at most 60 Hz, `srs_control::MAX_PWM_PERIOD_S`). Per the gait
//!   convention (`srs_control::gait`) chamber A is open at the start of each PWM period and B
//!   at its end, so the shim configures channel B with its on-time at the period's end
//!   (inverted polarity / down-counting); with complementary duties the valves never overlap;
//! * the Hall sensor is the raw ADC count handed to [`Module::sample`].
//!
//! # Calibration
//!
//! The angle comes from `srs_control::HallCalibration` (the tanh curve the simulator and the
//! sensing service share), one curve each side of CAL_ZERO so the map's two gains apply.
//! CAL_GAIN_POS/NEG are read as the curve's slope at zero, µrad per count
//! (`scale_rad / span_counts`); writing one rescales that side's curve. ANGLE reads 0 and
//! STATUS.CAL_VALID is clear while the calibration is invalid.
//!
//! # Local ILC
//!
//! With ILC_ENABLE = 1 (and a valid ILC_GAIN, ILC_DESIRED_*), the module runs Eq. 5 itself
//! (`srs_control::Ilc`): the master sends the bang-bang gait, the module tells the half-period
//! from which chamber the master drives (A > B: positive) and replaces the duties by its
//! learned `u⁺` (A = u⁺, B = 1 − u⁺) or `u⁻` (B = u⁻, A = 1 − u⁻). A gait period is a
//! positive half then a negative one; its amplitudes are the largest angle either way.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]

mod regs;

pub use regs::{IMAGE_LEN, RegisterFile};

use embedded_hal::pwm::SetDutyCycle;
use srs_control::Half;
use srs_control::hall::HallCalibration;
use srs_control::ilc::{Ilc, IlcConfig, IlcStage, IlcState};
use srs_wire::i2c::{self as map, control, status};
use srs_wire::payload::{DUTY_SCALE, angle_to_mrad, duty_to_q, q_to_duty};

/// Default ILC_GAIN: the paper's k = 0.3.
pub const ILC_GAIN_DEFAULT: u16 = 3000;
/// Default ILC_DESIRED_POS/NEG: the paper's 0.7 rad straight-gait amplitude.
pub const ILC_DESIRED_DEFAULT_MRAD: i16 = 700;

/// Hall calibration, one curve each side of the zero reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Used for readings at or above `pos.zero_counts` (bending left, positive angles).
    pub pos: HallCalibration,
    /// Used below it.
    pub neg: HallCalibration,
}

impl Calibration {
    /// The same curve both sides.
    pub fn symmetric(c: HallCalibration) -> Self {
        Self { pos: c, neg: c }
    }

    /// Both curves valid and with one zero.
    pub fn is_valid(&self) -> bool {
        self.pos.validate().is_ok()
            && self.neg.validate().is_ok()
            && self.pos.zero_counts == self.neg.zero_counts
    }

    /// Bending angle [rad] of a raw reading.
    pub fn angle_rad(&self, raw: u16) -> f64 {
        let c = f64::from(raw);
        if c >= self.pos.zero_counts {
            self.pos.angle_from_counts(c)
        } else {
            self.neg.angle_from_counts(c)
        }
    }

    /// A reading no bend can produce: rail, or past a curve's asymptote (sensor unplugged,
    /// magnet lost).
    pub fn is_fault(&self, raw: u16) -> bool {
        let c = f64::from(raw);
        let side = if c >= self.pos.zero_counts {
            &self.pos
        } else {
            &self.neg
        };
        raw == 0 || c >= side.adc_max_counts || (c - side.zero_counts).abs() >= side.span_counts
    }

    /// The register value of a curve's slope at zero, µrad per count.
    fn gain_urad(c: &HallCalibration) -> i16 {
        let g = c.scale_rad / c.span_counts * 1e6;
        if g.is_finite() {
            libm_round(g).clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
        } else {
            0
        }
    }

    /// This calibration with the zero and gains written by the master.
    fn with_registers(&self, zero: u16, gain_pos: i16, gain_neg: i16) -> Self {
        let side = |c: &HallCalibration, gain: i16| HallCalibration {
            zero_counts: f64::from(zero),
            scale_rad: f64::from(gain) * 1e-6 * c.span_counts,
            ..*c
        };
        Self {
            pos: side(&self.pos, gain_pos),
            neg: side(&self.neg, gain_neg),
        }
    }
}

/// Round half away from zero without std.
fn libm_round(x: f64) -> f64 {
    if x >= 0.0 {
        (x + 0.5) as i64 as f64
    } else {
        (x - 0.5) as i64 as f64
    }
}

/// Counters, saturating.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ModuleStats {
    /// Failed `set_duty_cycle` calls (retried at the next poll).
    pub pwm_errors: u32,
    /// Times the watchdog vented the module.
    pub watchdog_trips: u32,
    /// Gait periods fed to the local ILC.
    pub ilc_periods: u32,
}

/// Local Eq. 5: one `Ilc` per direction so each tracks its own desired amplitude exactly.
#[derive(Debug, Clone)]
struct LocalIlc {
    pos: Ilc,
    neg: Ilc,
    prev: Option<Half>,
    in_period: bool,
    amp_pos: f32,
    amp_neg: f32,
    period: u32,
}

impl LocalIlc {
    fn config(gain: f32, desired: f32, open_loop_periods: f32) -> IlcConfig {
        IlcConfig {
            modules: 1,
            gain,
            open_loop_periods,
            initial_duty: 1.0,
            fixed_desired: Some(desired),
        }
    }

    /// A fresh start-up, or `None` when the registers hold an invalid configuration.
    fn new(gain: f32, d_pos: f32, d_neg: f32, open_loop: f32) -> Option<Self> {
        Some(Self {
            pos: Ilc::new(Self::config(gain, d_pos, open_loop)).ok()?,
            neg: Ilc::new(Self::config(gain, d_neg, open_loop)).ok()?,
            prev: None,
            in_period: false,
            amp_pos: 0.0,
            amp_neg: 0.0,
            period: 0,
        })
    }

    /// New gain/targets while learning: keep the learned duties (warm restart).
    fn retune(&self, gain: f32, d_pos: f32, d_neg: f32, open_loop: f32) -> Option<Self> {
        if self.pos.stage() != IlcStage::Learning || self.neg.stage() != IlcStage::Learning {
            return Self::new(gain, d_pos, d_neg, open_loop);
        }
        let resume = |ilc: &Ilc, d: f32| {
            let state = IlcState {
                base_desired: d,
                ..ilc.state()
            };
            Ilc::resume(Self::config(gain, d, open_loop), state).ok()
        };
        Some(Self {
            pos: resume(&self.pos, d_pos)?,
            neg: resume(&self.neg, d_neg)?,
            ..self.clone()
        })
    }

    fn forget_period(&mut self) {
        self.prev = None;
        self.in_period = false;
    }

    /// One sample under the master's duties; returns true when a period was fed to Eq. 5.
    fn track(&mut self, half: Option<Half>, angle: f32) -> bool {
        let mut fed = false;
        if half == Some(Half::Positive) && self.prev != Some(Half::Positive) {
            if self.in_period {
                self.period = self.period.saturating_add(1);
                // Amplitudes are ≥ 0 and finite by construction, so these cannot fail; an
                // error would leave the duties unchanged anyway.
                let _ = self
                    .pos
                    .on_period(self.period, &[self.amp_pos], &[self.amp_pos], 0.0);
                let _ = self
                    .neg
                    .on_period(self.period, &[self.amp_neg], &[self.amp_neg], 0.0);
                fed = true;
            }
            self.in_period = true;
            self.amp_pos = 0.0;
            self.amp_neg = 0.0;
        }
        if angle.is_finite() {
            match half {
                Some(Half::Positive) => self.amp_pos = self.amp_pos.max(angle),
                Some(Half::Negative) => self.amp_neg = self.amp_neg.max(-angle),
                None => {}
            }
        }
        if half.is_some() {
            self.prev = half;
        }
        fed
    }

    /// Duties (A, B) that replace the master's in `half`.
    fn duties(&self, half: Half) -> (u16, u16) {
        match half {
            Half::Positive => {
                let u = self.pos.duty_pos().first().copied().unwrap_or(1.0);
                (duty_to_q(u), duty_to_q(1.0 - u))
            }
            Half::Negative => {
                let u = self.neg.duty_neg().first().copied().unwrap_or(1.0);
                (duty_to_q(1.0 - u), duty_to_q(u))
            }
        }
    }
}

/// The module controller over its two valve PWM channels.
pub struct Module<PA, PB> {
    pwm_a: PA,
    pwm_b: PB,
    /// `max_duty_cycle()` read once: the timer's period does not change at run time.
    max_a: u16,
    max_b: u16,
    applied_a: Option<u16>,
    applied_b: Option<u16>,
    regs: RegisterFile,
    cal: Calibration,
    angle_rad: f64,
    new_sample: bool,
    last_duty_write_ms: Option<u32>,
    watchdog_expired: bool,
    watchdog_latched: bool,
    vented: bool,
    ilc: Option<LocalIlc>,
    ilc_open_loop_periods: f32,
    stats: ModuleStats,
}

impl<PA: SetDutyCycle, PB: SetDutyCycle> Module<PA, PB> {
    /// A module with its stored calibration; valves vented until the master enables them.
    /// Reads each channel's `max_duty_cycle()` once; sets no duty until the first poll.
    pub fn new(pwm_a: PA, pwm_b: PB, cal: Calibration) -> Self {
        let mut regs = RegisterFile::new();
        regs.set_u16(
            map::CAL_ZERO,
            libm_round(cal.pos.zero_counts).clamp(0.0, 65535.0) as u16,
        );
        regs.set_u16(map::CAL_GAIN_POS, Calibration::gain_urad(&cal.pos) as u16);
        regs.set_u16(map::CAL_GAIN_NEG, Calibration::gain_urad(&cal.neg) as u16);
        regs.set_u16(map::ILC_GAIN, ILC_GAIN_DEFAULT);
        regs.set_u16(map::ILC_DESIRED_POS, ILC_DESIRED_DEFAULT_MRAD as u16);
        regs.set_u16(map::ILC_DESIRED_NEG, ILC_DESIRED_DEFAULT_MRAD as u16);
        let mut m = Self {
            max_a: pwm_a.max_duty_cycle(),
            max_b: pwm_b.max_duty_cycle(),
            pwm_a,
            pwm_b,
            applied_a: None,
            applied_b: None,
            regs,
            cal,
            angle_rad: 0.0,
            new_sample: false,
            last_duty_write_ms: None,
            watchdog_expired: false,
            watchdog_latched: false,
            vented: true,
            ilc: None,
            ilc_open_loop_periods: IlcConfig::paper(1).open_loop_periods,
            stats: ModuleStats::default(),
        };
        m.update_status();
        m
    }

    /// Gives the PWM channels back.
    pub fn release(self) -> (PA, PB) {
        (self.pwm_a, self.pwm_b)
    }

    /// The valve channels (a host shim reads what the timers put out).
    pub fn pwm(&self) -> (&PA, &PB) {
        (&self.pwm_a, &self.pwm_b)
    }

    pub fn registers(&self) -> &RegisterFile {
        &self.regs
    }

    /// For a shim that serves the bus from the register file directly.
    pub fn registers_mut(&mut self) -> &mut RegisterFile {
        &mut self.regs
    }

    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    pub fn stats(&self) -> &ModuleStats {
        &self.stats
    }

    /// Duties (A, B) in 1/10000 last applied to the PWM channels (`None`: not yet, or failed).
    pub fn applied(&self) -> (Option<u16>, Option<u16>) {
        (self.applied_a, self.applied_b)
    }

    /// True while both chambers are held vented.
    pub fn is_vented(&self) -> bool {
        self.vented
    }

    /// Learned (u⁺, u⁻) of the local ILC while it is active.
    pub fn ilc_duties(&self) -> Option<(f32, f32)> {
        let ilc = self.ilc.as_ref()?;
        Some((
            ilc.pos.duty_pos().first().copied()?,
            ilc.neg.duty_neg().first().copied()?,
        ))
    }

    /// Periods the local ILC waits open loop after it is enabled (default: the paper's 1.5).
    pub fn set_ilc_open_loop_periods(&mut self, periods: f32) {
        self.ilc_open_loop_periods = periods;
    }

    /// A master write (`reg` = first byte of the transfer) at `now_ms`.
    pub fn i2c_write(&mut self, reg: u8, bytes: &[u8], now_ms: u32) {
        self.regs.write(reg, bytes);
        self.take_duty_write(now_ms);
    }

    /// A master read from `reg`.
    pub fn i2c_read(&self, reg: u8, buf: &mut [u8]) {
        self.regs.read(reg, buf);
    }

    /// The calibration the master committed with CAL_COMMIT, once, for the shim to store in
    /// flash (embedded-hal has no flash trait).
    pub fn take_calibration_commit(&mut self) -> Option<Calibration> {
        core::mem::take(&mut self.regs.commit_requested).then_some(self.cal)
    }

    /// A Hall sensor reading (raw ADC counts) at `now_ms`, then [`poll`](Self::poll).
    pub fn sample(&mut self, raw: u16, now_ms: u32) {
        self.regs.set_u16(map::RAW, raw);
        let count = self.regs.u16(map::SAMPLE_COUNT).wrapping_add(1);
        self.regs.set_u16(map::SAMPLE_COUNT, count);
        self.angle_rad = self.cal.angle_rad(raw);
        self.new_sample = true;
        self.publish_angle();
        self.poll(now_ms);
    }

    /// Applies register changes, the watchdog and the ILC to the valves. Call from the main
    /// loop at least at the master's tick rate.
    pub fn poll(&mut self, now_ms: u32) {
        self.take_duty_write(now_ms);
        if core::mem::take(&mut self.regs.clear_faults) {
            self.watchdog_latched = false;
        }
        if core::mem::take(&mut self.regs.cal_written) {
            self.cal = self.cal.with_registers(
                self.regs.u16(map::CAL_ZERO),
                self.regs.i16(map::CAL_GAIN_POS),
                self.regs.i16(map::CAL_GAIN_NEG),
            );
            self.angle_rad = self.cal.angle_rad(self.regs.u16(map::RAW));
            self.publish_angle();
        }
        if core::mem::take(&mut self.regs.ilc_written) {
            self.reconfigure_ilc();
        }

        let wd = u32::from(self.regs.u16(map::WATCHDOG_MS));
        if wd != 0
            && !self.watchdog_expired
            && self
                .last_duty_write_ms
                .is_some_and(|t| now_ms.wrapping_sub(t) >= wd)
        {
            // Zeroing the registers too: a read shows what the valves do, and only a fresh
            // duty write can open them again.
            self.watchdog_expired = true;
            self.watchdog_latched = true;
            self.regs.set_u16(map::DUTY_A, 0);
            self.regs.set_u16(map::DUTY_B, 0);
            self.stats.watchdog_trips = self.stats.watchdog_trips.saturating_add(1);
        }

        let ctl = self.regs.u8(map::CONTROL);
        self.vented =
            self.watchdog_expired || ctl & control::VENT != 0 || ctl & control::ENABLE == 0;
        let (a, b) = (self.regs.u16(map::DUTY_A), self.regs.u16(map::DUTY_B));
        let half = if a > b {
            Some(Half::Positive)
        } else if b > a {
            Some(Half::Negative)
        } else {
            None
        };
        let sample = core::mem::take(&mut self.new_sample).then_some(self.angle_rad as f32);
        let target = match (&mut self.ilc, self.vented) {
            (_, true) => {
                if let Some(ilc) = &mut self.ilc {
                    // A vented stretch is no gait period to learn from.
                    ilc.forget_period();
                }
                (0, 0)
            }
            (Some(ilc), false) => {
                if let Some(angle) = sample
                    && ilc.track(half, angle)
                {
                    self.stats.ilc_periods = self.stats.ilc_periods.saturating_add(1);
                }
                half.map_or((a, b), |h| ilc.duties(h))
            }
            (None, false) => (a, b),
        };
        self.apply(target);
        self.update_status();
    }

    fn take_duty_write(&mut self, now_ms: u32) {
        if core::mem::take(&mut self.regs.duty_written) {
            self.last_duty_write_ms = Some(now_ms);
            self.watchdog_expired = false;
        }
    }

    fn publish_angle(&mut self) {
        let mrad = if self.cal.is_valid() {
            angle_to_mrad(self.angle_rad as f32)
        } else {
            0
        };
        self.regs.set_u16(map::ANGLE, mrad as u16);
    }

    fn reconfigure_ilc(&mut self) {
        if self.regs.u8(map::ILC_ENABLE) != 1 {
            self.ilc = None;
            return;
        }
        let gain = q_to_duty(self.regs.u16(map::ILC_GAIN).min(DUTY_SCALE));
        let d_pos = f32::from(self.regs.i16(map::ILC_DESIRED_POS)) / 1000.0;
        let d_neg = f32::from(self.regs.i16(map::ILC_DESIRED_NEG)) / 1000.0;
        let ol = self.ilc_open_loop_periods;
        self.ilc = match &self.ilc {
            Some(old) => old.retune(gain, d_pos, d_neg, ol),
            None => LocalIlc::new(gain, d_pos, d_neg, ol),
        };
    }

    /// Sets the channels whose duty changed, or whose last set failed.
    fn apply(&mut self, (a, b): (u16, u16)) {
        if self.applied_a != Some(a) {
            self.applied_a = match self.pwm_a.set_duty_cycle(scale(a, self.max_a)) {
                Ok(()) => Some(a),
                Err(_) => {
                    self.stats.pwm_errors = self.stats.pwm_errors.saturating_add(1);
                    None
                }
            };
        }
        if self.applied_b != Some(b) {
            self.applied_b = match self.pwm_b.set_duty_cycle(scale(b, self.max_b)) {
                Ok(()) => Some(b),
                Err(_) => {
                    self.stats.pwm_errors = self.stats.pwm_errors.saturating_add(1);
                    None
                }
            };
        }
    }

    fn update_status(&mut self) {
        let mut s = 0;
        if self.vented {
            s |= status::VENTED;
        }
        if self.ilc.is_some() {
            s |= status::ILC_ACTIVE;
        }
        if self.cal.is_valid() {
            s |= status::CAL_VALID;
        }
        if self.cal.is_fault(self.regs.u16(map::RAW)) {
            s |= status::SENSOR_FAULT;
        }
        if self.watchdog_latched {
            s |= status::WATCHDOG_TRIPPED;
        }
        self.regs.set_u8(map::STATUS, s);
    }
}

/// Duty 1/10000 to timer counts, rounded.
fn scale(q: u16, max: u16) -> u16 {
    let q = u32::from(q.min(DUTY_SCALE));
    ((q * u32::from(max) + u32::from(DUTY_SCALE) / 2) / u32::from(DUTY_SCALE)) as u16
}
