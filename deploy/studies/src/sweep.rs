//! Paper appendix, Fig. A1: speed vs gait frequency under ILC and under the PID baseline, several
//! snakes (seeds), and the bending-angle MSE against the sinusoid the PID tracks.
//!
//! Each run is one snake (fabrication spread drawn from its seed) at one frequency under one law,
//! in the [`Harness`] (sim + sensing + controller on the sim clock). The same seed is used for
//! both laws and every frequency of a repeat, so a repeat is "one robot tested across the sweep".
//!
//! Measurement window: the first `settle_periods` gait periods are skipped (the supply ramps up,
//! the ILC runs open loop, observes, then learns: with the paper's 1.5 open-loop periods its 5th
//! update is applied at the end of period 8; the PID's integrators settle within a few periods),
//! then `measure_periods` whole periods are measured:
//! * speed = path length of the centroid sampled once per gait period (which removes the lateral
//!   undulation) over the window time; the centroid is the sim's centre of mass;
//! * MSE = mean over the window's 60 Hz samples and over the modules of
//!   `(θ_i − A sin ψ_i)²` in deg², with `θ_i` the sensed bending angle, `ψ_i = ωt − iΔβ` the
//!   module's gait phase (see `srs_control::gait`) and `A` the ILC's desired amplitude (ILC) or
//!   the PID's reference amplitude (PID). Also reported: the phase lag `δ` of the response's
//!   fundamental and the MSE against `A sin(ψ_i − δ)` (the same reference shifted by that lag),
//!   which separates shape error from delay.
//!
//! PID amplitude: by default ([`PidAmplitude::MatchIlc`]) the PID tracks the amplitude the ILC
//! chose for the same snake and frequency, so both laws bend equally far and the comparison is
//! about wave shape and timing; [`PidAmplitude::Config`] uses `pid.amplitude` of the config.

use crate::harness::{Harness, Law};
use anyhow::{Context, Result, bail, ensure};
use srs_control::pid::PidGains;
use srs_scenario::Scenario;
use srs_sim::{Pose, SimParams};
use std::path::Path;

pub use srs_controller::{ControllerConfig, GainsToml};

/// Loads a controller config file (`[gait]`, `[ilc]`, `[pid]`), e.g. `deploy/config/pid.toml`.
pub fn load_controller_config(path: &Path) -> Result<ControllerConfig> {
    ControllerConfig::load(path).with_context(|| format!("loading {}", path.display()))
}

/// Where the PID's reference amplitude comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PidAmplitude {
    /// `pid.amplitude` of the controller config.
    Config,
    /// The ILC's desired amplitude for the same snake and frequency (ILC runs first).
    MatchIlc,
}

#[derive(Debug, Clone)]
pub struct SweepConfig {
    pub params: SimParams,
    /// Controller settings for both laws; `[gait]` frequency and phase delay are overridden
    /// per run by the sweep.
    pub controller: ControllerConfig,
    pub frequencies: Vec<f64>,
    pub phase_delay: f64,
    pub repeats: usize,
    /// Repeat `r` uses seed `base_seed + r`.
    pub base_seed: u64,
    pub settle_periods: u32,
    pub measure_periods: u32,
    pub pid_amplitude: PidAmplitude,
    /// Frequencies whose repeat-0 runs keep an angle trace (Fig. A1B).
    pub trace_frequencies: Vec<f64>,
    /// Module whose angle is traced (0 = head).
    pub trace_module: usize,
    pub start: Pose,
}

impl SweepConfig {
    /// The sweep of a scenario like `ilc-straight.toml` (`[sweep]`, `[variation]`, seed, start)
    /// with the controller settings `controller` (e.g. `deploy/config/pid.toml`).
    pub fn from_scenario(
        sc: &Scenario,
        mut params: SimParams,
        controller: ControllerConfig,
    ) -> Result<Self> {
        let Some(sw) = &sc.sweep else {
            bail!(
                "scenario {}: the ILC-vs-PID study needs a [sweep] section",
                sc.name
            );
        };
        if let Some(v) = &sc.variation {
            params = params.with_variation(v.chamber_gain, v.flow_rate);
        }
        if let Some(psi) = sc.gait.as_ref().and_then(|g| g.supply_psi) {
            params = params.with_supply_psi(psi);
        }
        let phase_delay = sw
            .phase_delay
            .or(sc.gait.as_ref().map(|g| g.phase_delay))
            .unwrap_or(controller.gait.phase_delay);
        let mut controller = controller;
        controller.gait.modules = params.body.modules;
        controller.gait.phi = 0.0;
        controller.gait.enable = true;
        let lo = sw.frequencies.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = sw
            .frequencies
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let start = sc.start.unwrap_or_default();
        let cfg = Self {
            params,
            controller,
            frequencies: sw.frequencies.clone(),
            phase_delay,
            repeats: sw.repeats,
            base_seed: sc.seed.unwrap_or(1),
            settle_periods: 10,
            measure_periods: 8,
            pid_amplitude: PidAmplitude::MatchIlc,
            trace_frequencies: if lo < hi { vec![lo, hi] } else { vec![lo] },
            trace_module: 0,
            start,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<()> {
        ensure!(!self.frequencies.is_empty(), "sweep: no frequencies");
        for &f in &self.frequencies {
            ensure!(
                f.is_finite() && f > 0.0 && f <= 10.0,
                "sweep: frequency {f} Hz outside (0, 10]"
            );
        }
        ensure!(self.repeats >= 1, "sweep: repeats must be >= 1");
        ensure!(self.measure_periods >= 1, "sweep: measure_periods >= 1");
        ensure!(
            self.phase_delay.is_finite(),
            "sweep: phase delay not finite"
        );
        ensure!(
            self.trace_module < self.params.body.modules,
            "sweep: trace module {} outside the snake's {} modules",
            self.trace_module,
            self.params.body.modules
        );
        self.controller.validate()?;
        Ok(())
    }

    fn run_config(&self, frequency: f64) -> ControllerConfig {
        let mut c = self.controller.clone();
        c.gait.frequency = frequency;
        c.gait.phase_delay = self.phase_delay;
        c
    }
}

/// One module's bending angle and reference over the last periods of a run.
#[derive(Debug, Clone, Default)]
pub struct AngleTrace {
    pub module: usize,
    pub t: Vec<f64>,
    /// Sensed angle, rad.
    pub angle: Vec<f64>,
    /// `A sin ψ_i`, rad.
    pub reference: Vec<f64>,
}

/// One run: one law, one frequency, one seed.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub law: Law,
    pub frequency: f64,
    pub seed: u64,
    /// Forward speed over the window, m/s.
    pub speed: f64,
    /// Reference amplitude A, rad (ILC: its desired amplitude; PID: its reference).
    pub amplitude: f64,
    /// Mean of the eight half-period amplitudes in the last completed period, rad.
    pub amp_mean: f64,
    /// Largest |amplitude − A| / A among them.
    pub amp_max_rel_err: f64,
    /// MSE against `A sin ψ_i`, deg², mean over modules.
    pub mse_deg2: f64,
    /// Phase lag of the response's fundamental behind `ψ_i`, deg, mean over modules.
    pub lag_deg: f64,
    /// MSE against `A sin(ψ_i − δ_i)` with each module's own lag δ_i, deg².
    pub mse_lag_removed_deg2: f64,
    /// Amplitude of the bend's fundamental (first harmonic at the gait frequency), rad, mean
    /// over modules: the travelling wave that propels the snake.
    pub fundamental: f64,
    /// Amplitude of the bend's 3rd harmonic, rad, mean over modules.
    pub third_harmonic: f64,
    /// Per module, head to tail: lag (deg) and fundamental amplitude (rad).
    pub module_lag_deg: Vec<f64>,
    pub module_fundamental: Vec<f64>,
    pub trace: Option<AngleTrace>,
}

/// Running sums of one module's error against `A sin ψ` (exact lag-shifted MSE afterwards).
#[derive(Debug, Clone, Copy, Default)]
struct ErrSums {
    n: f64,
    th2: f64,
    th_s: f64,
    th_c: f64,
    ss: f64,
    cc: f64,
    sc: f64,
    err2: f64,
    /// Σθ sin 3ψ, Σθ cos 3ψ: the 3rd harmonic, in phase in every module when 3Δβ = 2π.
    th_s3: f64,
    th_c3: f64,
}

impl ErrSums {
    fn add(&mut self, theta: f64, psi: f64, a: f64) {
        let (s, c) = psi.sin_cos();
        self.n += 1.0;
        self.th2 += theta * theta;
        self.th_s += theta * s;
        self.th_c += theta * c;
        self.ss += s * s;
        self.cc += c * c;
        self.sc += s * c;
        self.err2 += (theta - a * s).powi(2);
        let (s3, c3) = (3.0 * psi).sin_cos();
        self.th_s3 += theta * s3;
        self.th_c3 += theta * c3;
    }

    fn mse(&self) -> f64 {
        self.err2 / self.n
    }

    /// Lag δ of the fundamental: θ ≈ C sin(ψ − δ) ⇒ Σθ sinψ ∝ cos δ, Σθ cosψ ∝ −sin δ.
    fn lag(&self) -> f64 {
        (-self.th_c).atan2(self.th_s)
    }

    /// C of the fundamental `C sin(ψ − δ)` (least squares over whole periods).
    fn fundamental(&self) -> f64 {
        2.0 * self.th_s.hypot(self.th_c) / self.n
    }

    fn third_harmonic(&self) -> f64 {
        2.0 * self.th_s3.hypot(self.th_c3) / self.n
    }

    /// MSE against `a sin(ψ − δ)`, expanded so the sums above suffice.
    fn mse_shifted(&self, a: f64, d: f64) -> f64 {
        let (sd, cd) = d.sin_cos();
        let cross = cd * self.th_s - sd * self.th_c;
        let sq = self.ss * cd * cd - 2.0 * self.sc * sd * cd + self.cc * sd * sd;
        (self.th2 - 2.0 * a * cross + a * a * sq) / self.n
    }
}

/// Runs one law at one frequency on one seed. `pid_amplitude` overrides `pid.amplitude`;
/// `gains` overrides `pid.gains`.
pub fn run_one(
    cfg: &SweepConfig,
    law: Law,
    frequency: f64,
    seed: u64,
    pid_amplitude: Option<f64>,
    gains: Option<&[GainsToml]>,
    keep_trace: bool,
) -> Result<RunResult> {
    let mut cc = cfg.run_config(frequency);
    if let Some(a) = pid_amplitude {
        cc.pid.amplitude = a as f32;
    }
    if let Some(g) = gains {
        cc.pid.gains = g.to_vec();
    }
    let n = cc.gait.modules;
    let delay = cc.gait.phase_delay;
    let period = 1.0 / frequency;
    let mut h = Harness::new(cfg.params.clone(), seed, &cc, law, cfg.start)?;
    let t0 = f64::from(cfg.settle_periods) * period;
    h.run_until(t0, |_, _| {})?;
    let amplitude = match law {
        Law::Pid => f64::from(cc.pid.amplitude),
        // Straight gait: desired_pos = desired_neg = the observed minimum.
        _ => h.controller().map_or(0.0, |c| c.command(0).desired_pos[0]),
    };
    ensure!(
        amplitude > 0.0,
        "{} at {frequency} Hz: no reference amplitude after {} periods (raise settle_periods)",
        law.as_str(),
        cfg.settle_periods
    );
    let mut sums = vec![ErrSums::default(); n];
    let mut last = None;
    let mut trace = keep_trace.then(|| AngleTrace {
        module: cfg.trace_module,
        ..AngleTrace::default()
    });
    // The figure shows the last two periods of the window.
    let trace_from = t0 + f64::from(cfg.measure_periods.saturating_sub(2)) * period;
    let mut pose = h.sim.pose();
    let mut path = 0.0;
    for k in 1..=cfg.measure_periods {
        h.run_until(t0 + f64::from(k) * period, |_, tick| {
            let Some(s) = &tick.state else { return };
            for (i, acc) in sums.iter_mut().enumerate() {
                let psi = s.gait_phase - i as f64 * delay;
                acc.add(s.angle[i], psi, amplitude);
            }
            if let Some(tr) = trace.as_mut().filter(|_| tick.t >= trace_from) {
                let i = tr.module;
                tr.t.push(tick.t);
                tr.angle.push(s.angle[i]);
                tr.reference
                    .push(amplitude * (s.gait_phase - i as f64 * delay).sin());
            }
            if s.amplitudes_valid != 0 {
                last = Some(*s);
            }
        })?;
        let p = h.sim.pose();
        path += (p.x - pose.x).hypot(p.y - pose.y);
        pose = p;
    }
    let window = f64::from(cfg.measure_periods) * period;
    let deg2 = (180.0 / std::f64::consts::PI).powi(2);
    let lags: Vec<f64> = sums.iter().map(ErrSums::lag).collect();
    let nf = n as f64;
    let (amp_mean, amp_max_rel_err) = last.map_or((f64::NAN, f64::NAN), |s| {
        let amps: Vec<f64> = s.amp_pos[..n]
            .iter()
            .chain(&s.amp_neg[..n])
            .copied()
            .collect();
        let mean = amps.iter().sum::<f64>() / amps.len() as f64;
        let err = amps
            .iter()
            .map(|a| (a - amplitude).abs() / amplitude)
            .fold(0.0, f64::max);
        (mean, err)
    });
    Ok(RunResult {
        law,
        frequency,
        seed,
        speed: path / window,
        amplitude,
        amp_mean,
        amp_max_rel_err,
        mse_deg2: sums.iter().map(ErrSums::mse).sum::<f64>() / nf * deg2,
        lag_deg: lags.iter().sum::<f64>() / nf * 180.0 / std::f64::consts::PI,
        mse_lag_removed_deg2: sums
            .iter()
            .zip(&lags)
            .map(|(s, &d)| s.mse_shifted(amplitude, d))
            .sum::<f64>()
            / nf
            * deg2,
        fundamental: sums.iter().map(ErrSums::fundamental).sum::<f64>() / nf,
        third_harmonic: sums.iter().map(ErrSums::third_harmonic).sum::<f64>() / nf,
        module_lag_deg: lags.iter().map(|d| d.to_degrees()).collect(),
        module_fundamental: sums.iter().map(ErrSums::fundamental).collect(),
        trace,
    })
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    pub mean: f64,
    pub sd: f64,
    pub n: usize,
}

impl Stats {
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Self {
        let v: Vec<f64> = xs.into_iter().collect();
        let n = v.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                sd: f64::NAN,
                n,
            };
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Self { mean, sd, n }
    }
}

/// Both laws at one frequency, over the repeats.
#[derive(Debug, Clone)]
pub struct SweepRow {
    pub frequency: f64,
    pub ilc_speed: Stats,
    pub pid_speed: Stats,
    pub ilc_mse: Stats,
    pub pid_mse: Stats,
    pub ilc_mse_lag_removed: Stats,
    pub pid_mse_lag_removed: Stats,
    pub ilc_lag_deg: Stats,
    pub pid_lag_deg: Stats,
    pub ilc_amplitude: Stats,
    pub pid_amplitude: Stats,
    pub ilc_fundamental: Stats,
    pub pid_fundamental: Stats,
    pub ilc_third: Stats,
    pub pid_third: Stats,
}

#[derive(Debug, Clone)]
pub struct SweepResult {
    pub rows: Vec<SweepRow>,
    pub runs: Vec<RunResult>,
}

impl SweepResult {
    pub fn row(&self, frequency: f64) -> Option<&SweepRow> {
        self.rows
            .iter()
            .find(|r| (r.frequency - frequency).abs() < 1e-9)
    }

    /// The traced run of `law` at `frequency`, if it kept one.
    pub fn trace(&self, law: Law, frequency: f64) -> Option<&AngleTrace> {
        self.runs
            .iter()
            .filter(|r| r.law == law && (r.frequency - frequency).abs() < 1e-9)
            .find_map(|r| r.trace.as_ref())
    }
}

/// Number of runs [`run_sweep`] makes.
pub fn run_count(cfg: &SweepConfig) -> usize {
    cfg.frequencies.len() * cfg.repeats * 2
}

/// The whole sweep; `progress(done, total, what)` after every run.
pub fn run_sweep(
    cfg: &SweepConfig,
    mut progress: impl FnMut(usize, usize, &str),
) -> Result<SweepResult> {
    cfg.validate()?;
    let total = run_count(cfg);
    let mut runs = Vec::with_capacity(total);
    let mut rows = Vec::new();
    for &f in &cfg.frequencies {
        let keep = cfg.trace_frequencies.iter().any(|t| (t - f).abs() < 1e-9);
        let (mut ilc, mut pid) = (Vec::new(), Vec::new());
        for r in 0..cfg.repeats {
            let seed = cfg.base_seed + r as u64;
            let trace = keep && r == 0;
            let a = run_one(cfg, Law::Ilc, f, seed, None, None, trace)?;
            progress(runs.len() + 1, total, &format!("ILC {f:.1} Hz"));
            let amp = match cfg.pid_amplitude {
                PidAmplitude::MatchIlc => Some(a.amplitude),
                PidAmplitude::Config => None,
            };
            runs.push(a.clone());
            ilc.push(a);
            let b = run_one(cfg, Law::Pid, f, seed, amp, None, trace)?;
            progress(runs.len() + 1, total, &format!("PID {f:.1} Hz"));
            runs.push(b.clone());
            pid.push(b);
        }
        let st = |v: &[RunResult], g: fn(&RunResult) -> f64| Stats::of(v.iter().map(g));
        rows.push(SweepRow {
            frequency: f,
            ilc_speed: st(&ilc, |r| r.speed),
            pid_speed: st(&pid, |r| r.speed),
            ilc_mse: st(&ilc, |r| r.mse_deg2),
            pid_mse: st(&pid, |r| r.mse_deg2),
            ilc_mse_lag_removed: st(&ilc, |r| r.mse_lag_removed_deg2),
            pid_mse_lag_removed: st(&pid, |r| r.mse_lag_removed_deg2),
            ilc_lag_deg: st(&ilc, |r| r.lag_deg),
            pid_lag_deg: st(&pid, |r| r.lag_deg),
            ilc_amplitude: st(&ilc, |r| r.amplitude),
            pid_amplitude: st(&pid, |r| r.amplitude),
            ilc_fundamental: st(&ilc, |r| r.fundamental),
            pid_fundamental: st(&pid, |r| r.fundamental),
            ilc_third: st(&ilc, |r| r.third_harmonic),
            pid_third: st(&pid, |r| r.third_harmonic),
        });
    }
    Ok(SweepResult { rows, runs })
}

/// Grid search for the PID gains ("manually tuned for best performance", made reproducible):
/// one gain set shared by the modules, scored by the mean bending-angle MSE over `frequencies`
/// on a seed of its own (not one of the sweep's), PID amplitude as in the sweep.
#[derive(Debug, Clone)]
pub struct TuneConfig {
    pub kp: Vec<f32>,
    pub ki: Vec<f32>,
    pub kd: Vec<f32>,
    pub frequencies: Vec<f64>,
    pub seed: u64,
}

impl Default for TuneConfig {
    fn default() -> Self {
        Self {
            // Earlier grids (kp 1..32, ki 0..80, kd 0..0.3) had their best at the largest ki;
            // this one brackets the optimum on every axis.
            kp: vec![2.0, 4.0, 8.0, 12.0],
            ki: vec![20.0, 40.0, 80.0, 160.0, 320.0],
            kd: vec![0.0, 0.1, 0.2, 0.3],
            frequencies: vec![0.1, 0.4, 0.7, 1.0],
            seed: 1000,
        }
    }
}

#[derive(Debug, Clone)]
pub struct TuneRow {
    pub gains: PidGains,
    /// MSE per tuning frequency, deg².
    pub mse_deg2: Vec<f64>,
    pub speed: Vec<f64>,
    /// Mean MSE, deg² (lower is better).
    pub score: f64,
}

/// Every gain set of the grid, best first.
pub fn tune_pid(
    cfg: &SweepConfig,
    tune: &TuneConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<TuneRow>> {
    cfg.validate()?;
    let amps: Vec<Option<f64>> =
        tune.frequencies
            .iter()
            .map(|&f| match cfg.pid_amplitude {
                PidAmplitude::MatchIlc => run_one(cfg, Law::Ilc, f, tune.seed, None, None, false)
                    .map(|r| Some(r.amplitude)),
                PidAmplitude::Config => Ok(None),
            })
            .collect::<Result<_>>()?;
    let total = tune.kp.len() * tune.ki.len() * tune.kd.len();
    let mut rows = Vec::with_capacity(total);
    for &kp in &tune.kp {
        for &ki in &tune.ki {
            for &kd in &tune.kd {
                let g = [GainsToml { kp, ki, kd }];
                let (mut mse, mut speed) = (Vec::new(), Vec::new());
                for (&f, &a) in tune.frequencies.iter().zip(&amps) {
                    let r = run_one(cfg, Law::Pid, f, tune.seed, a, Some(&g), false)?;
                    mse.push(r.mse_deg2);
                    speed.push(r.speed);
                }
                let score = mse.iter().sum::<f64>() / mse.len() as f64;
                rows.push(TuneRow {
                    gains: PidGains { kp, ki, kd },
                    mse_deg2: mse,
                    speed,
                    score,
                });
                progress(rows.len(), total);
            }
        }
    }
    rows.sort_by(|a, b| a.score.total_cmp(&b.score));
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_sums_recover_lag_and_shape() {
        // θ = 0.5 sin(ψ − 0.3): the lag is 0.3 rad and the shifted MSE vanishes.
        let mut e = ErrSums::default();
        for k in 0..600 {
            let psi = k as f64 / 600.0 * std::f64::consts::TAU;
            e.add(0.5 * (psi - 0.3).sin(), psi, 0.5);
        }
        assert!((e.lag() - 0.3).abs() < 1e-9);
        assert!(e.mse_shifted(0.5, e.lag()) < 1e-12);
        // Unshifted: |2A sin(δ/2)|² / 2.
        let expect = (2.0f64 * 0.5 * 0.15f64.sin()).powi(2) / 2.0;
        assert!((e.mse() - expect).abs() < 1e-9, "{} vs {expect}", e.mse());
        assert!((e.mse_shifted(0.5, 0.0) - e.mse()).abs() < 1e-12);
        assert!((e.fundamental() - 0.5).abs() < 1e-9);
        assert!(e.third_harmonic() < 1e-9);
    }

    #[test]
    fn stats() {
        let s = Stats::of([1.0, 2.0, 3.0]);
        assert_eq!((s.mean, s.n), (2.0, 3));
        assert!((s.sd - 1.0).abs() < 1e-12);
        assert_eq!(Stats::of([4.0]).sd, 0.0);
        assert!(Stats::of([]).mean.is_nan());
    }
}
