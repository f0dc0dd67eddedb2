//! PID baseline of the paper's appendix: per module, track a sinusoidal bending-angle reference
//! `θ_ref,i = A sin(ψ_i)` (ψ_i the module's gait phase, see [`crate::gait`]) by adjusting the
//! valve duty at the control rate (60 Hz, the valves' limit).
//!
//! The controller's output `v ∈ [−1, 1]` is the net drive, chamber A minus chamber B. The gait
//! gives chamber A the duty `u⁺` in the positive half-period and `1 − u⁻` in the negative one
//! (B the complement), so `u⁺ = (1 + v)/2` and `u⁻ = (1 − v)/2` produce the drive `v` whichever
//! half is under way.

use crate::MAX_MODULES;
use core::fmt;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain, drive per rad.
    pub kp: f32,
    /// Integral gain, drive per rad·s.
    pub ki: f32,
    /// Derivative gain, drive per rad/s.
    pub kd: f32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PidError {
    Gain { module: usize, value: f32 },
    Amplitude(f32),
    ModuleCount(usize),
}

impl fmt::Display for PidError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Gain { module, value } => {
                write!(f, "pid.gains[{module}]: {value} must be finite and >= 0")
            }
            Self::Amplitude(a) => write!(f, "pid.amplitude: {a} rad must be finite and > 0"),
            Self::ModuleCount(n) => write!(f, "pid.modules: {n} outside 1..={MAX_MODULES}"),
        }
    }
}

impl core::error::Error for PidError {}

/// One PID loop with a clamped output and conditional integration (no wind-up at saturation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    pub gains: PidGains,
    integral: f32,
    prev_error: Option<f32>,
}

impl Pid {
    pub fn new(gains: PidGains) -> Self {
        Self {
            gains,
            integral: 0.0,
            prev_error: None,
        }
    }

    /// Output in [−1, 1] for `error` (reference − measured, rad) after `dt` seconds.
    pub fn step(&mut self, error: f32, dt: f32) -> f32 {
        let derivative = match self.prev_error {
            Some(p) if dt > 0.0 => (error - p) / dt,
            _ => 0.0,
        };
        self.prev_error = Some(error);
        let g = self.gains;
        let trial = g.kp * error + g.ki * (self.integral + error * dt) + g.kd * derivative;
        // Integrate only while that does not push further into saturation.
        if trial.abs() < 1.0 || trial.signum() != error.signum() {
            self.integral += error * dt;
        }
        (g.kp * error + g.ki * self.integral + g.kd * derivative).clamp(-1.0, 1.0)
    }

    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.prev_error = None;
    }
}

/// Per-module sinusoid tracking for the whole snake.
#[derive(Debug, Clone)]
pub struct SinusoidPid {
    modules: usize,
    /// Reference amplitude A, rad.
    pub amplitude: f32,
    pids: [Pid; MAX_MODULES],
}

impl SinusoidPid {
    pub fn new(modules: usize, amplitude: f32, gains: &[PidGains]) -> Result<Self, PidError> {
        if modules == 0 || modules > MAX_MODULES {
            return Err(PidError::ModuleCount(modules));
        }
        if !(amplitude.is_finite() && amplitude > 0.0) {
            return Err(PidError::Amplitude(amplitude));
        }
        let mut pids = [Pid::new(PidGains {
            kp: 0.0,
            ki: 0.0,
            kd: 0.0,
        }); MAX_MODULES];
        for (i, pid) in pids.iter_mut().enumerate().take(modules) {
            // One gain set for all modules, or one per module.
            let g = gains
                .get(i)
                .or(gains.last())
                .copied()
                .ok_or(PidError::Gain {
                    module: i,
                    value: f32::NAN,
                })?;
            for value in [g.kp, g.ki, g.kd] {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(PidError::Gain { module: i, value });
                }
            }
            *pid = Pid::new(g);
        }
        Ok(Self {
            modules,
            amplitude,
            pids,
        })
    }

    /// Reference angle of module `i` at gait clock `phase` (ωt, rad), rad.
    pub fn reference(&self, i: usize, phase: f32, phase_delay: f32) -> f32 {
        self.amplitude * libm::sinf(phase - i as f32 * phase_delay)
    }

    /// One control step: measured angles → (u⁺, u⁻) per module.
    pub fn update(
        &mut self,
        phase: f32,
        phase_delay: f32,
        angles: &[f32],
        dt: f32,
        duty_pos: &mut [f32; MAX_MODULES],
        duty_neg: &mut [f32; MAX_MODULES],
    ) {
        for i in 0..self.modules.min(angles.len()) {
            let error = self.reference(i, phase, phase_delay) - angles[i];
            let v = if error.is_finite() {
                self.pids[i].step(error, dt)
            } else {
                0.0
            };
            duty_pos[i] = 0.5 * (1.0 + v);
            duty_neg[i] = 0.5 * (1.0 - v);
        }
    }

    pub fn reset(&mut self) {
        self.pids.iter_mut().for_each(Pid::reset);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: PidGains = PidGains {
        kp: 2.0,
        ki: 1.0,
        kd: 0.05,
    };

    #[test]
    fn drives_toward_the_reference_and_clamps() {
        let mut p = Pid::new(G);
        assert!(p.step(0.2, 1.0 / 60.0) > 0.0);
        assert_eq!(p.step(10.0, 1.0 / 60.0), 1.0);
        assert_eq!(p.step(-10.0, 1.0 / 60.0), -1.0);
    }

    #[test]
    fn no_wind_up_while_saturated() {
        let mut p = Pid::new(PidGains {
            kp: 1.0,
            ki: 5.0,
            kd: 0.0,
        });
        for _ in 0..600 {
            p.step(2.0, 1.0 / 60.0);
        }
        // Right after the error flips, the output follows (a wound-up integral would hold +1).
        assert!(p.step(-0.5, 1.0 / 60.0) < 0.5);
    }

    #[test]
    fn tracks_a_first_order_plant() {
        // θ' = (0.8 v − θ)/τ with τ = 0.1 s: the loop must follow a 0.5 rad, 0.2 Hz sinusoid.
        let mut c = SinusoidPid::new(
            1,
            0.5,
            &[PidGains {
                kp: 6.0,
                ki: 10.0,
                kd: 0.0,
            }],
        )
        .unwrap();
        let (mut theta, dt) = (0.0f32, 1.0 / 60.0);
        let (mut up, mut un) = ([0.0; MAX_MODULES], [0.0; MAX_MODULES]);
        let mut sq = 0.0;
        let n = 60 * 20;
        for k in 0..n {
            let phase = 2.0 * core::f32::consts::PI * 0.2 * k as f32 * dt;
            c.update(phase, 0.0, &[theta], dt, &mut up, &mut un);
            let v = up[0] - un[0];
            theta += dt * (0.8 * v - theta) / 0.1;
            if k > n / 2 {
                sq += (c.reference(0, phase, 0.0) - theta).powi(2);
            }
        }
        let rms = (sq / (n / 2) as f32).sqrt();
        assert!(rms < 0.05, "rms tracking error {rms} rad");
        assert!((up[0] + un[0] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn bad_config_is_named() {
        assert!(matches!(
            SinusoidPid::new(4, 0.7, &[]),
            Err(PidError::Gain { module: 0, .. })
        ));
        let neg = PidGains { kp: -1.0, ..G };
        assert!(matches!(
            SinusoidPid::new(2, 0.7, &[G, neg]),
            Err(PidError::Gain { module: 1, .. })
        ));
        assert!(SinusoidPid::new(4, f32::NAN, &[G]).is_err());
        assert!(SinusoidPid::new(9, 0.7, &[G]).is_err());
    }
}
