//! Serpentine gait, paper Eq. 1: `S_i = u_i sign(sin(ωt + β_i) + φ)`.
//!
//! # Conventions (the one place they are written down)
//!
//! * Modules are numbered from the **head** (`0`) to the **tail** (`n-1`).
//! * `β_i = −i·Δβ`: module `i+1` repeats what module `i` did `Δβ/ω` seconds
//!   earlier, so the curvature wave travels head → tail and the snake moves
//!   head first. (With `β_i = +i·Δβ` and head-to-tail numbering the wave runs
//!   tail → head and the body goes tail first.)
//! * Module phase `ψ_i(t) = 2π f t − i·Δβ`. Half-period **positive** when
//!   `sin ψ_i + φ ≥ 0` (the `sign(0) = +1` tie goes positive), negative otherwise.
//! * Positive half: chamber **A** gets PWM duty `u⁺_i`, chamber **B** gets
//!   `1 − u⁺_i`. Negative half: chamber **B** gets `u⁻_i`, chamber **A**
//!   `1 − u⁻_i`. Chamber A is the one whose pressure bends the module towards
//!   positive curvature (see the simulator for the geometric meaning).
//! * PWM: chamber A is open at the start of each PWM period, chamber B at its
//!   end (`A open ⇔ frac < d_A`, `B open ⇔ frac ≥ 1 − d_B`), so with
//!   complementary duties exactly one valve is open at any time.
//! * "Open" connects the chamber to the supply; "closed" vents it.
//! * Disabled gait: every valve closed, i.e. every chamber vents.

use core::f64::consts::TAU;
use core::fmt;

/// Largest number of modules a gait command can drive (eight ILC duties per
/// direction fit the message layout).
pub const MAX_MODULES: usize = 8;
/// Longest valve PWM period: the solenoid valves resolve at most 60 Hz (appendix).
pub const MAX_PWM_PERIOD_S: f32 = 1.0 / 60.0;
/// Highest gait frequency accepted; far above what the valves can follow.
pub const MAX_FREQUENCY_HZ: f32 = 10.0;

/// Why a [`GaitParams`] was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GaitError {
    /// `modules` outside `1..=MAX_MODULES`.
    ModuleCount(usize),
    /// Frequency not finite or outside `[0, MAX_FREQUENCY_HZ]`.
    Frequency(f32),
    /// Phase delay not finite.
    PhaseDelay(f32),
    /// Steering offset not finite or `|φ| > 1` (beyond 1 the gait never switches).
    SteeringOffset(f32),
    /// A duty (`positive` tells which list) not finite or outside `[0, 1]`.
    Duty {
        module: usize,
        positive: bool,
        value: f32,
    },
    /// PWM period not finite, not positive or longer than [`MAX_PWM_PERIOD_S`].
    PwmPeriod(f32),
}

impl fmt::Display for GaitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::ModuleCount(n) => write!(f, "module count {n} outside 1..={MAX_MODULES}"),
            Self::Frequency(v) => {
                write!(f, "gait frequency {v} Hz outside [0, {MAX_FREQUENCY_HZ}]")
            }
            Self::PhaseDelay(v) => write!(f, "phase delay {v} rad is not finite"),
            Self::SteeringOffset(v) => write!(f, "steering offset {v} outside [-1, 1]"),
            Self::Duty {
                module,
                positive,
                value,
            } => write!(
                f,
                "duty u{}[{module}] = {value} outside [0, 1]",
                if positive { '+' } else { '-' }
            ),
            Self::PwmPeriod(v) => write!(f, "PWM period {v} s outside (0, 1/60]"),
        }
    }
}

impl core::error::Error for GaitError {}

/// Gait parameters as commanded (paper Eq. 1 plus the ILC duties of Eq. 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitParams {
    /// Gait frequency f = ω/2π [Hz].
    pub frequency_hz: f32,
    /// Phase delay Δβ between neighbouring modules [rad] (π/2 default, 2π/3 in the appendix).
    pub phase_delay_rad: f32,
    /// Steering offset φ [-] (calibrated range ±0.3).
    pub steering_offset: f32,
    /// Number of modules driven, `1..=MAX_MODULES`.
    pub modules: usize,
    /// u⁺_i: duty of chamber A in module i's positive half-period.
    pub duty_pos: [f32; MAX_MODULES],
    /// u⁻_i: duty of chamber B in module i's negative half-period.
    pub duty_neg: [f32; MAX_MODULES],
    /// Valve PWM period [s], at most 1/60 s.
    pub pwm_period_s: f32,
    /// false: all chambers vent.
    pub enabled: bool,
}

impl GaitParams {
    /// Bang-bang straight gait (`u = 1` everywhere), PWM at 60 Hz.
    pub fn bang_bang(modules: usize, frequency_hz: f32, phase_delay_rad: f32) -> Self {
        Self {
            frequency_hz,
            phase_delay_rad,
            steering_offset: 0.0,
            modules,
            duty_pos: [1.0; MAX_MODULES],
            duty_neg: [1.0; MAX_MODULES],
            pwm_period_s: MAX_PWM_PERIOD_S,
            enabled: true,
        }
    }

    /// Checks every field; see [`GaitError`].
    pub fn validate(&self) -> Result<(), GaitError> {
        if self.modules == 0 || self.modules > MAX_MODULES {
            return Err(GaitError::ModuleCount(self.modules));
        }
        if !(self.frequency_hz.is_finite() && (0.0..=MAX_FREQUENCY_HZ).contains(&self.frequency_hz))
        {
            return Err(GaitError::Frequency(self.frequency_hz));
        }
        if !self.phase_delay_rad.is_finite() {
            return Err(GaitError::PhaseDelay(self.phase_delay_rad));
        }
        if !(self.steering_offset.is_finite() && self.steering_offset.abs() <= 1.0) {
            return Err(GaitError::SteeringOffset(self.steering_offset));
        }
        for (list, positive) in [(&self.duty_pos, true), (&self.duty_neg, false)] {
            // Unused slots are checked too: a NaN there is a corrupt command.
            for (module, &value) in list.iter().enumerate() {
                if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                    return Err(GaitError::Duty {
                        module,
                        positive,
                        value,
                    });
                }
            }
        }
        // A hair of slack so an f64 1/60 rounded to f32 still passes.
        if !(self.pwm_period_s.is_finite()
            && self.pwm_period_s > 0.0
            && self.pwm_period_s <= MAX_PWM_PERIOD_S * (1.0 + 1e-6))
        {
            return Err(GaitError::PwmPeriod(self.pwm_period_s));
        }
        Ok(())
    }
}

/// Sign of `S_i`, i.e. which half-period a module is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Half {
    /// `sin ψ_i + φ ≥ 0`: chamber A drives (positive curvature).
    #[default]
    Positive,
    /// `sin ψ_i + φ < 0`: chamber B drives (negative curvature).
    Negative,
}

/// Instantaneous valve state of one module.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChamberValves {
    /// Chamber A connected to the supply (false: venting).
    pub a: bool,
    /// Chamber B connected to the supply (false: venting).
    pub b: bool,
}

/// What one module is told to do at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModuleDrive {
    pub half: Half,
    /// PWM duty of chamber A in this half-period.
    pub duty_a: f32,
    /// PWM duty of chamber B in this half-period.
    pub duty_b: f32,
    /// Valve states after PWM.
    pub valves: ChamberValves,
    /// Index of this module's own gait cycle, `floor(ψ_i / 2π)`; starts at
    /// `-1` for trailing modules at `t = 0` because `β_i ≤ 0`.
    pub cycle: i64,
}

/// Gait evaluated at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GaitOutput {
    /// Number of valid entries in `drive`.
    pub modules: usize,
    pub drive: [ModuleDrive; MAX_MODULES],
    /// Gait period index `floor(f t)` (the ILC iteration counter).
    pub period: u64,
    /// Half-period index `floor(2 f t)` of the head module's unshifted wave.
    pub half_period: u64,
    /// Position inside the current period, `[0, 1)`.
    pub phase: f64,
}

impl GaitOutput {
    /// The valid module entries.
    pub fn drives(&self) -> &[ModuleDrive] {
        &self.drive[..self.modules.min(MAX_MODULES)]
    }
}

/// A validated gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    params: GaitParams,
    /// cos/sin of β_i = −iΔβ, so one sin/cos per evaluation serves every
    /// module (angle addition) — the firmware's gait clock runs at kHz.
    beta_cos: [f64; MAX_MODULES],
    beta_sin: [f64; MAX_MODULES],
}

impl Gait {
    pub fn new(params: GaitParams) -> Result<Self, GaitError> {
        params.validate()?;
        let mut beta_cos = [1.0; MAX_MODULES];
        let mut beta_sin = [0.0; MAX_MODULES];
        for i in 0..params.modules {
            let beta = -(i as f64) * f64::from(params.phase_delay_rad);
            beta_cos[i] = libm::cos(beta);
            beta_sin[i] = libm::sin(beta);
        }
        Ok(Self {
            params,
            beta_cos,
            beta_sin,
        })
    }

    pub fn params(&self) -> &GaitParams {
        &self.params
    }

    /// Gait and valves at time `t` [s] since the gait clock started
    /// (negative or non-finite `t` is treated as 0).
    pub fn valve_states(&self, t: f64) -> GaitOutput {
        let t = sanitize(t);
        self.valve_states_at(f64::from(self.params.frequency_hz) * t, t)
    }

    /// Gait at an explicit phase: `cycles` = ∫ f dt (lets a clock keep phase
    /// continuous across frequency changes), `pwm_time` [s] drives the valve PWM.
    pub fn valve_states_at(&self, cycles: f64, pwm_time: f64) -> GaitOutput {
        let p = &self.params;
        let cycles = sanitize(cycles);
        let pwm_time = sanitize(pwm_time);
        let period = libm::floor(cycles);
        let mut out = GaitOutput {
            modules: p.modules,
            period: period as u64,
            half_period: libm::floor(2.0 * cycles) as u64,
            phase: (cycles - period).clamp(0.0, 1.0 - f64::EPSILON),
            ..GaitOutput::default()
        };
        let pwm_frac = pwm_fraction(pwm_time, f64::from(p.pwm_period_s));
        // Head phase reduced to one period first: keeps sin accurate for long runs.
        let wt = TAU * (cycles - period);
        let (sin_wt, cos_wt) = libm::sincos(wt);
        for i in 0..p.modules {
            // Eq. 1 with β_i = −iΔβ (head leads): sin(ωt + β_i) by angle addition.
            let sin_psi = sin_wt * self.beta_cos[i] + cos_wt * self.beta_sin[i];
            let shift = i as f64 * f64::from(p.phase_delay_rad) / TAU;
            let cycle = libm::floor(cycles - shift) as i64;
            let (half, duty_a, duty_b) = if sin_psi + f64::from(p.steering_offset) >= 0.0 {
                (Half::Positive, p.duty_pos[i], 1.0 - p.duty_pos[i])
            } else {
                (Half::Negative, 1.0 - p.duty_neg[i], p.duty_neg[i])
            };
            let valves = if p.enabled {
                ChamberValves {
                    a: pwm_frac < f64::from(duty_a),
                    b: pwm_frac >= 1.0 - f64::from(duty_b),
                }
            } else {
                ChamberValves::default()
            };
            let (duty_a, duty_b) = if p.enabled {
                (duty_a, duty_b)
            } else {
                (0.0, 0.0)
            };
            out.drive[i] = ModuleDrive {
                half,
                duty_a,
                duty_b,
                valves,
                cycle,
            };
        }
        out
    }
}

fn sanitize(t: f64) -> f64 {
    if t.is_finite() && t > 0.0 { t } else { 0.0 }
}

/// Fraction `[0, 1)` of the PWM period elapsed at `t`.
fn pwm_fraction(t: f64, period: f64) -> f64 {
    let x = t / period;
    (x - libm::floor(x)).clamp(0.0, 1.0 - f64::EPSILON)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::FRAC_PI_2;
    use proptest::prelude::*;

    fn gait(f: f32, db: f32, phi: f32) -> Gait {
        let mut p = GaitParams::bang_bang(4, f, db);
        p.steering_offset = phi;
        Gait::new(p).unwrap()
    }

    #[test]
    fn rejects_bad_params() {
        let ok = GaitParams::bang_bang(4, 1.0, FRAC_PI_2);
        assert!(ok.validate().is_ok());
        let mut p = ok;
        p.modules = 0;
        assert_eq!(p.validate(), Err(GaitError::ModuleCount(0)));
        p.modules = 9;
        assert!(p.validate().is_err());
        let mut p = ok;
        p.frequency_hz = f32::NAN;
        assert!(matches!(p.validate(), Err(GaitError::Frequency(_))));
        p.frequency_hz = -1.0;
        assert!(p.validate().is_err());
        let mut p = ok;
        p.phase_delay_rad = f32::INFINITY;
        assert!(p.validate().is_err());
        let mut p = ok;
        p.steering_offset = 1.5;
        assert!(p.validate().is_err());
        let mut p = ok;
        p.duty_neg[7] = 1.01;
        assert_eq!(
            p.validate(),
            Err(GaitError::Duty {
                module: 7,
                positive: false,
                value: 1.01
            })
        );
        let mut p = ok;
        p.pwm_period_s = 0.02;
        assert!(matches!(p.validate(), Err(GaitError::PwmPeriod(_))));
        p.pwm_period_s = 0.0;
        assert!(p.validate().is_err());
    }

    #[test]
    fn wave_travels_head_to_tail() {
        // Module i+1 must reproduce module i's half sequence Δβ/ω later.
        let g = gait(1.0, FRAC_PI_2, 0.0);
        let lag = 0.25; // s, = (π/2)/(2π·1 Hz)
        for k in 0..400 {
            let t = 1.0 + k as f64 * 0.01 + 0.003;
            let now = g.valve_states(t);
            let later = g.valve_states(t + lag);
            for i in 0..3 {
                assert_eq!(now.drive[i].half, later.drive[i + 1].half, "t={t} i={i}");
            }
        }
    }

    #[test]
    fn head_switches_first() {
        // Just after t = 0 the head (ψ_0 = 0+) is positive, module 1 (ψ = −π/2) negative.
        let out = gait(1.0, FRAC_PI_2, 0.0).valve_states(0.01);
        assert_eq!(out.drive[0].half, Half::Positive);
        assert_eq!(out.drive[1].half, Half::Negative);
        assert_eq!(out.drive[0].cycle, 0);
        assert_eq!(out.drive[1].cycle, -1);
    }

    #[test]
    fn bang_bang_valves_follow_sign() {
        let g = gait(1.0, FRAC_PI_2, 0.0);
        let out = g.valve_states(0.1);
        assert_eq!(out.drive[0].valves, ChamberValves { a: true, b: false });
        assert_eq!(out.drive[1].valves, ChamberValves { a: false, b: true });
    }

    #[test]
    fn disabled_vents_everything() {
        let mut p = GaitParams::bang_bang(4, 1.0, FRAC_PI_2);
        p.enabled = false;
        let g = Gait::new(p).unwrap();
        for k in 0..100 {
            for d in g.valve_states(k as f64 * 0.013).drives() {
                assert_eq!(d.valves, ChamberValves::default());
            }
        }
    }

    #[test]
    fn counters() {
        let g = gait(1.5, FRAC_PI_2, 0.0);
        let out = g.valve_states(2.0);
        assert_eq!(out.period, 3);
        assert_eq!(out.half_period, 6);
        assert!(out.phase < 1e-9);
        let out = g.valve_states(f64::NAN);
        assert_eq!(out.period, 0);
    }

    #[test]
    fn positive_offset_lengthens_positive_half() {
        for (phi, expect_more) in [(0.3f32, true), (-0.3, false)] {
            let g = gait(1.0, FRAC_PI_2, phi);
            let n = 10_000;
            let pos = (0..n)
                .filter(|k| g.valve_states(*k as f64 / n as f64).drive[0].half == Half::Positive)
                .count();
            assert_eq!(pos > n / 2, expect_more, "phi={phi} pos={pos}");
            // Positive fraction = 1/2 + asin(φ)/π.
            let expect = 0.5 + libm::asin(f64::from(phi)) / core::f64::consts::PI;
            assert!((pos as f64 / n as f64 - expect).abs() < 2e-3);
        }
    }

    proptest! {
        #[test]
        fn duties_complementary_and_pwm_fraction(
            f in 0.05f32..3.0, db in -4.0f32..4.0, phi in -1.0f32..=1.0,
            up in 0.0f32..=1.0, un in 0.0f32..=1.0, t0 in 0.0f64..100.0,
        ) {
            let mut p = GaitParams::bang_bang(8, f, db);
            p.steering_offset = phi;
            p.duty_pos = [up; MAX_MODULES];
            p.duty_neg = [un; MAX_MODULES];
            p.pwm_period_s = 0.01;
            let g = Gait::new(p).unwrap();
            let out = g.valve_states(t0);
            for d in out.drives() {
                prop_assert!((d.duty_a + d.duty_b - 1.0).abs() < 1e-6);
                let u = match d.half { Half::Positive => d.duty_a, Half::Negative => d.duty_b };
                prop_assert_eq!(u, if d.half == Half::Positive { up } else { un });
            }
            // Over one PWM period (gait frozen: f tiny relative to 100 Hz PWM is not
            // guaranteed, so sample with the gait phase held) chamber A's open fraction is its duty.
            let cycles = f64::from(f) * t0;
            let n = 1000;
            let mut open_a = [0usize; MAX_MODULES];
            let mut open_b = [0usize; MAX_MODULES];
            for k in 0..n {
                let o = g.valve_states_at(cycles, (k as f64 + 0.5) / n as f64 * 0.01);
                for (i, d) in o.drives().iter().enumerate() {
                    prop_assert!(!(d.valves.a && d.valves.b), "both valves open");
                    open_a[i] += usize::from(d.valves.a);
                    open_b[i] += usize::from(d.valves.b);
                }
            }
            for (i, d) in out.drives().iter().enumerate() {
                prop_assert!((open_a[i] as f32 / n as f32 - d.duty_a).abs() <= 2.0 / n as f32);
                prop_assert!((open_b[i] as f32 / n as f32 - d.duty_b).abs() <= 2.0 / n as f32);
            }
        }

        #[test]
        fn never_panics(
            f in proptest::num::f32::ANY, db in proptest::num::f32::ANY,
            phi in proptest::num::f32::ANY, u in proptest::num::f32::ANY,
            n in 0usize..12, t in proptest::num::f64::ANY, pwm in proptest::num::f32::ANY,
        ) {
            let p = GaitParams {
                frequency_hz: f, phase_delay_rad: db, steering_offset: phi, modules: n,
                duty_pos: [u; MAX_MODULES], duty_neg: [u; MAX_MODULES],
                pwm_period_s: pwm, enabled: true,
            };
            if let Ok(g) = Gait::new(p) {
                let out = g.valve_states(t);
                prop_assert!(out.phase >= 0.0 && out.phase < 1.0);
                prop_assert_eq!(out.drives().len(), n);
            }
        }

        #[test]
        fn module_lags_by_phase_delay(f in 0.1f32..2.0, db in 0.1f32..3.0, t in 0.0f64..50.0) {
            let g = gait(f, db, 0.0);
            let lag = f64::from(db) / (core::f64::consts::TAU * f64::from(f));
            let now = g.valve_states(t);
            let later = g.valve_states(t + lag);
            // Skip instants within rounding of a switch.
            let psi = core::f64::consts::TAU * f64::from(f) * t;
            if libm::sin(psi).abs() > 1e-3 {
                prop_assert_eq!(now.drive[0].half, later.drive[1].half);
            }
        }
    }
}
