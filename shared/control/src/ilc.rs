//! Iterative learning control, paper Eq. 5 and §4: `u_n = clamp(u_{n−1} + k e_{n−1}, 0, 1)`.
//!
//! Eight inputs for four modules: `u⁺_i` and `u⁻_i`, the valve duties of module `i` in its
//! positive and negative half-periods. One iteration is one gait period; `e_{n−1}` is the desired
//! minus the measured bending amplitude of that module and direction in the period just ended.
//!
//! Start-up (paper §4, Fig. 4A): the gait runs open loop while the supply reaches full flow
//! (1.5 periods by default), the first whole period after that is observed, and the smallest
//! amplitude measured in it becomes the desired one (every module can reach it: a straight gait).
//! Learning starts with the next period.
//!
//! Convergence: near a steady state the amplitude responds to the duty with a gain
//! `G = ∂A/∂u` (rad per unit duty), so one iteration maps the error `e ← (1 − kG) e`. The error
//! shrinks iff `|1 − kG| < 1`, i.e. `0 < kG < 2`; `kG = 1` is dead-beat. With the SRS-4's
//! `G` of about 0.5–1.5 rad, the paper's `k = 0.3` gives a factor of 0.55–0.85 per period: the
//! "gentle convergence" of Fig. 4A. Clamping to `[0, 1]` cannot wind up: an input held at a bound
//! resumes learning as soon as the error changes sign.
//!
//! Steering (§5.3): for `φ ∈ [0, 0.3]` the large-bend side keeps the straight amplitude (0.7 rad in
//! the paper) and the small-bend side is interpolated linearly down to 0.4/0.7 of it at `φ = 0.3`;
//! negative `φ` mirrors the two sides. A positive `φ` lengthens the positive half-period (Eq. 1),
//! so the positive direction is the large-bend side.

use crate::MAX_MODULES;
use core::fmt;

/// Steering offset of the calibrated range's end (paper §5.3).
pub const PHI_MAX: f32 = 0.3;
/// Small-side amplitude at `|φ| = PHI_MAX`, as a fraction of the large side (0.4 rad / 0.7 rad).
pub const SMALL_SIDE_RATIO: f32 = 0.4 / 0.7;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IlcConfig {
    pub modules: usize,
    /// Learning gain k of Eq. 5 (duty per rad).
    pub gain: f32,
    /// Gait periods run open loop before the observation period starts.
    pub open_loop_periods: f32,
    /// Duty of every chamber before learning (1 = bang-bang).
    pub initial_duty: f32,
    /// A fixed straight-gait amplitude (rad) instead of the observed minimum, e.g. the 0.7 rad
    /// the steering calibration assumes.
    pub fixed_desired: Option<f32>,
}

impl IlcConfig {
    pub fn paper(modules: usize) -> Self {
        Self {
            modules,
            gain: 0.3,
            open_loop_periods: 1.5,
            initial_duty: 1.0,
            fixed_desired: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IlcError {
    ModuleCount(usize),
    Gain(f32),
    OpenLoopPeriods(f32),
    InitialDuty(f32),
    Desired(f32),
    /// A measured amplitude was NaN, infinite or negative.
    Amplitude {
        module: usize,
        positive: bool,
        value: f32,
    },
    /// A resumed state's duty outside [0, 1].
    ResumeDuty {
        module: usize,
        value: f32,
    },
}

impl fmt::Display for IlcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::ModuleCount(n) => write!(f, "ilc.modules: {n} outside 1..={MAX_MODULES}"),
            Self::Gain(k) => write!(f, "ilc.gain: {k} must be finite and > 0"),
            Self::OpenLoopPeriods(p) => {
                write!(f, "ilc.open_loop_periods: {p} must be finite and >= 0")
            }
            Self::InitialDuty(u) => write!(f, "ilc.initial_duty: {u} outside [0, 1]"),
            Self::Desired(d) => write!(f, "ilc.desired: {d} rad must be finite and > 0"),
            Self::Amplitude {
                module,
                positive,
                value,
            } => write!(
                f,
                "measured {} amplitude of module {module} is {value}: must be finite and >= 0",
                if positive { "positive" } else { "negative" }
            ),
            Self::ResumeDuty { module, value } => {
                write!(
                    f,
                    "resumed duty of module {module} is {value}: outside [0, 1]"
                )
            }
        }
    }
}

impl core::error::Error for IlcError {}

/// Where the controller is in its start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IlcStage {
    /// Supply ramping; duties held at the initial value.
    OpenLoop,
    /// The period under way is the one whose smallest amplitude becomes the desired one.
    Observing,
    /// Eq. 5 runs once per period.
    Learning,
}

/// The learned state that a restarted controller resumes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IlcState {
    pub duty_pos: [f32; MAX_MODULES],
    pub duty_neg: [f32; MAX_MODULES],
    /// Straight-gait amplitude the learning tracks, rad.
    pub base_desired: f32,
    /// Learning iterations done.
    pub iteration: u32,
}

#[derive(Debug, Clone)]
pub struct Ilc {
    cfg: IlcConfig,
    stage: IlcStage,
    duty_pos: [f32; MAX_MODULES],
    duty_neg: [f32; MAX_MODULES],
    base_desired: f32,
    iteration: u32,
    /// Gait period index (completed periods) at which observation begins.
    observe_from: u32,
}

fn check(cfg: &IlcConfig) -> Result<(), IlcError> {
    if cfg.modules == 0 || cfg.modules > MAX_MODULES {
        return Err(IlcError::ModuleCount(cfg.modules));
    }
    if !(cfg.gain.is_finite() && cfg.gain > 0.0) {
        return Err(IlcError::Gain(cfg.gain));
    }
    if !(cfg.open_loop_periods.is_finite() && cfg.open_loop_periods >= 0.0) {
        return Err(IlcError::OpenLoopPeriods(cfg.open_loop_periods));
    }
    if !(0.0..=1.0).contains(&cfg.initial_duty) {
        return Err(IlcError::InitialDuty(cfg.initial_duty));
    }
    if let Some(d) = cfg.fixed_desired
        && !(d.is_finite() && d > 0.0)
    {
        return Err(IlcError::Desired(d));
    }
    Ok(())
}

impl Ilc {
    pub fn new(cfg: IlcConfig) -> Result<Self, IlcError> {
        check(&cfg)?;
        Ok(Self {
            cfg,
            stage: IlcStage::OpenLoop,
            duty_pos: [cfg.initial_duty; MAX_MODULES],
            duty_neg: [cfg.initial_duty; MAX_MODULES],
            base_desired: cfg.fixed_desired.unwrap_or(0.0),
            iteration: 0,
            // Observation starts at the first period boundary at or after the open-loop time.
            observe_from: libm::ceilf(cfg.open_loop_periods) as u32,
        })
    }

    /// Resumes learning from a saved state (warm restart): no open loop, no new observation.
    pub fn resume(cfg: IlcConfig, state: IlcState) -> Result<Self, IlcError> {
        let mut ilc = Self::new(cfg)?;
        if !(state.base_desired.is_finite() && state.base_desired > 0.0) {
            return Err(IlcError::Desired(state.base_desired));
        }
        for i in 0..cfg.modules {
            for value in [state.duty_pos[i], state.duty_neg[i]] {
                if !(0.0..=1.0).contains(&value) {
                    return Err(IlcError::ResumeDuty { module: i, value });
                }
            }
        }
        ilc.duty_pos = state.duty_pos;
        ilc.duty_neg = state.duty_neg;
        ilc.base_desired = state.base_desired;
        ilc.iteration = state.iteration;
        ilc.stage = IlcStage::Learning;
        Ok(ilc)
    }

    pub fn stage(&self) -> IlcStage {
        self.stage
    }

    pub fn state(&self) -> IlcState {
        IlcState {
            duty_pos: self.duty_pos,
            duty_neg: self.duty_neg,
            base_desired: self.base_desired,
            iteration: self.iteration,
        }
    }

    pub fn duty_pos(&self) -> &[f32] {
        &self.duty_pos[..self.cfg.modules]
    }

    pub fn duty_neg(&self) -> &[f32] {
        &self.duty_neg[..self.cfg.modules]
    }

    /// Desired (positive, negative) amplitude for steering offset `phi` (§5.3); zero until the
    /// observation period has set the straight amplitude.
    pub fn desired(&self, phi: f32) -> (f32, f32) {
        let large = self.base_desired;
        let s = (libm::fabsf(phi) / PHI_MAX).clamp(0.0, 1.0);
        let small = large * (1.0 - s * (1.0 - SMALL_SIDE_RATIO));
        if phi >= 0.0 {
            (large, small)
        } else {
            (small, large)
        }
    }

    /// Feeds the amplitudes measured in gait period `period` (1 = the first whole period after
    /// the gait started) under steering offset `phi`. Returns whether the duties changed.
    pub fn on_period(
        &mut self,
        period: u32,
        amp_pos: &[f32],
        amp_neg: &[f32],
        phi: f32,
    ) -> Result<bool, IlcError> {
        let n = self.cfg.modules;
        for i in 0..n {
            for (positive, value) in [(true, amp_pos.get(i)), (false, amp_neg.get(i))] {
                let v = value.copied().unwrap_or(f32::NAN);
                if !(v.is_finite() && v >= 0.0) {
                    return Err(IlcError::Amplitude {
                        module: i,
                        positive,
                        value: v,
                    });
                }
            }
        }
        match self.stage {
            IlcStage::OpenLoop => {
                if period >= self.observe_from {
                    self.stage = IlcStage::Observing;
                }
                // The period that just ended at `observe_from` is still open loop; observation
                // covers the next one.
                Ok(false)
            }
            IlcStage::Observing => {
                if self.cfg.fixed_desired.is_none() {
                    self.base_desired = amp_pos[..n]
                        .iter()
                        .chain(&amp_neg[..n])
                        .copied()
                        .fold(f32::INFINITY, f32::min);
                }
                self.stage = IlcStage::Learning;
                Ok(false)
            }
            IlcStage::Learning => {
                let (d_pos, d_neg) = self.desired(phi);
                let k = self.cfg.gain;
                for i in 0..n {
                    // Eq. 5 with saturation.
                    self.duty_pos[i] =
                        (self.duty_pos[i] + k * (d_pos - amp_pos[i])).clamp(0.0, 1.0);
                    self.duty_neg[i] =
                        (self.duty_neg[i] + k * (d_neg - amp_neg[i])).clamp(0.0, 1.0);
                }
                self.iteration += 1;
                Ok(true)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A static plant: amplitude = clamp(G u + c, 0, A_max) per input.
    fn plant(u: f32, g: f32, c: f32) -> f32 {
        (g * u + c).clamp(0.0, 2.0)
    }

    fn run(ilc: &mut Ilc, gains: &[(f32, f32)], periods: u32, phi: f32) -> (Vec<f32>, Vec<f32>) {
        let mut last = (vec![], vec![]);
        for p in 1..=periods {
            let ap: Vec<f32> = (0..gains.len())
                .map(|i| plant(ilc.duty_pos[i], gains[i].0, gains[i].1))
                .collect();
            let an: Vec<f32> = (0..gains.len())
                .map(|i| plant(ilc.duty_neg[i], gains[i].0 * 0.9, gains[i].1))
                .collect();
            ilc.on_period(p, &ap, &an, phi).unwrap();
            last = (ap, an);
        }
        last
    }

    #[test]
    fn start_up_follows_the_paper() {
        let mut ilc = Ilc::new(IlcConfig::paper(4)).unwrap();
        let a = [0.8f32, 0.75, 0.9, 0.7];
        assert!(!ilc.on_period(1, &a, &a, 0.0).unwrap());
        assert_eq!(ilc.stage(), IlcStage::OpenLoop);
        // Period 2 ends the 1.5 open-loop periods; period 3 is observed.
        ilc.on_period(2, &a, &a, 0.0).unwrap();
        assert_eq!(ilc.stage(), IlcStage::Observing);
        ilc.on_period(3, &a, &[0.72, 0.66, 0.9, 0.8], 0.0).unwrap();
        assert_eq!(ilc.stage(), IlcStage::Learning);
        assert_eq!(ilc.desired(0.0), (0.66, 0.66));
        assert!(ilc.on_period(4, &a, &a, 0.0).unwrap());
        assert_eq!(ilc.state().iteration, 1);
        // u = 1 + 0.3 (0.66 − 0.8) for module 0.
        assert!((ilc.duty_pos()[0] - (1.0 - 0.3 * 0.14)).abs() < 1e-6);
    }

    #[test]
    fn steering_interpolates_the_small_side() {
        let cfg = IlcConfig {
            fixed_desired: Some(0.7),
            ..IlcConfig::paper(4)
        };
        let ilc = Ilc::new(cfg).unwrap();
        assert_eq!(ilc.desired(0.0), (0.7, 0.7));
        let (l, s) = ilc.desired(0.3);
        assert!((l - 0.7).abs() < 1e-6 && (s - 0.4).abs() < 1e-6, "{l} {s}");
        let (s2, l2) = ilc.desired(-0.15);
        assert!((l2 - 0.7).abs() < 1e-6 && (s2 - 0.55).abs() < 1e-6);
        assert_eq!(ilc.desired(0.5), ilc.desired(0.3));
    }

    #[test]
    fn bad_amplitudes_are_refused_and_change_nothing() {
        let mut ilc = Ilc::new(IlcConfig::paper(2)).unwrap();
        let before = ilc.state();
        let e = ilc
            .on_period(1, &[0.5, f32::NAN], &[0.5, 0.5], 0.0)
            .unwrap_err();
        assert!(matches!(
            e,
            IlcError::Amplitude {
                module: 1,
                positive: true,
                ..
            }
        ));
        assert!(
            ilc.on_period(1, &[0.5], &[0.5], 0.0).is_err(),
            "too few amplitudes"
        );
        assert_eq!(ilc.state(), before);
        assert!(
            Ilc::new(IlcConfig {
                gain: -1.0,
                ..IlcConfig::paper(2)
            })
            .is_err()
        );
        assert!(Ilc::new(IlcConfig::paper(9)).is_err());
    }

    #[test]
    fn resume_continues_learning() {
        let mut ilc = Ilc::new(IlcConfig::paper(4)).unwrap();
        let gains = [(0.9, 0.1), (0.7, 0.2), (0.8, 0.0), (1.0, 0.05)];
        run(&mut ilc, &gains, 8, 0.0);
        let saved = ilc.state();
        let mut back = Ilc::resume(IlcConfig::paper(4), saved).unwrap();
        assert_eq!(back.stage(), IlcStage::Learning);
        assert_eq!(back.state(), saved);
        let a = [0.5f32; 4];
        assert!(back.on_period(100, &a, &a, 0.0).unwrap());
        assert_eq!(back.state().iteration, saved.iteration + 1);
        let mut bad = saved;
        bad.duty_pos[2] = 1.5;
        assert!(Ilc::resume(IlcConfig::paper(4), bad).is_err());
    }

    proptest! {
        /// 0 < kG < 2 converges to the desired amplitude wherever it is reachable.
        #[test]
        fn converges_inside_the_stability_bound(kg in 0.05f32..1.95, c in 0.0f32..0.3) {
            let g = 1.0f32;
            let cfg = IlcConfig { gain: kg / g, fixed_desired: Some(0.6), ..IlcConfig::paper(1) };
            let mut ilc = Ilc::new(cfg).unwrap();
            let (ap, _) = run(&mut ilc, &[(g, c)], 400, 0.0);
            prop_assert!((ap[0] - 0.6).abs() < 1e-3, "kG={kg} c={c}: amplitude {}", ap[0]);
        }

        /// Beyond kG = 2 the error grows until the duty saturates: no convergence.
        #[test]
        fn diverges_outside_the_stability_bound(kg in 2.2f32..4.0) {
            let cfg = IlcConfig { gain: kg, fixed_desired: Some(0.6), initial_duty: 0.55, ..IlcConfig::paper(1) };
            let mut ilc = Ilc::new(cfg).unwrap();
            let (ap, _) = run(&mut ilc, &[(1.0, 0.0)], 60, 0.0);
            prop_assert!((ap[0] - 0.6).abs() > 1e-2);
        }

        /// Duties stay in [0, 1] whatever is measured, and an unreachable target saturates
        /// without winding up.
        #[test]
        fn saturation_holds_the_bounds(amps in proptest::collection::vec(0.0f32..3.0, 8)) {
            let mut ilc = Ilc::new(IlcConfig { fixed_desired: Some(0.7), ..IlcConfig::paper(4) }).unwrap();
            for p in 1..20 {
                ilc.on_period(p, &amps[..4], &amps[4..], 0.1).unwrap();
                for u in ilc.duty_pos().iter().chain(ilc.duty_neg()) {
                    prop_assert!((0.0..=1.0).contains(u));
                }
            }
        }
    }

    #[test]
    fn unreachable_target_recovers_at_once() {
        let cfg = IlcConfig {
            fixed_desired: Some(0.7),
            ..IlcConfig::paper(1)
        };
        let mut ilc = Ilc::new(cfg).unwrap();
        // Too weak for 20 periods: u pinned at 1.
        for p in 1..=20 {
            ilc.on_period(p, &[0.3], &[0.3], 0.0).unwrap();
        }
        assert_eq!(ilc.duty_pos()[0], 1.0);
        // Then too strong: the first update already moves it down (no integral wind-up).
        ilc.on_period(21, &[0.9], &[0.9], 0.0).unwrap();
        assert!(ilc.duty_pos()[0] < 1.0);
    }
}
