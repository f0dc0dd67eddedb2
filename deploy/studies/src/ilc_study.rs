//! Paper Fig. 4: the straight serpentine gait open loop and under ILC, same snake, same seed.
//!
//! Open loop the fabrication spread makes the eight half-period amplitudes unequal and the snake
//! veers; ILC observes one period after the supply has ramped up, takes the smallest amplitude as
//! the target, and equalises them period by period (Eq. 5), after which the centroid goes
//! straight. Targets (issue 4): all eight amplitudes within ±5 % of the desired one by the 5th
//! learning period; heading drift per metre reduced by ≥ 80 % against open loop.

use crate::harness::{Harness, Law};
use anyhow::{Result, bail};
use srs_control::ilc::IlcStage;
use srs_controller::ControllerConfig;
use srs_geom::wrap_angle;
use srs_scenario::Scenario;
use srs_sim::{Pose, SimParams};

#[derive(Debug, Clone)]
pub struct IlcStudyConfig {
    pub params: SimParams,
    pub seed: u64,
    pub duration: f64,
    pub controller: ControllerConfig,
    pub start: Pose,
}

impl IlcStudyConfig {
    /// The settings of a scenario like `ilc-straight.toml` ([gait], [ilc], [variation], seed).
    pub fn from_scenario(sc: &Scenario, mut params: SimParams) -> Result<Self> {
        let Some(g) = &sc.gait else {
            bail!("scenario {}: the ILC study needs a [gait] section", sc.name);
        };
        if let Some(v) = &sc.variation {
            params = params.with_variation(v.chamber_gain, v.flow_rate);
        }
        let mut c = ControllerConfig::default();
        c.gait.frequency = g.frequency;
        c.gait.phase_delay = g.phase_delay;
        c.gait.phi = g.steering_offset;
        c.gait.modules = params.body.modules;
        c.ilc.initial_duty = g.duty as f32;
        if let Some(i) = &sc.ilc {
            c.ilc.gain = i.gain as f32;
            c.ilc.open_loop_periods = i.open_loop_periods as f32;
        }
        c.validate()?;
        let start = sc.start.as_ref().map_or(Pose::default(), |p| Pose {
            x: p.x,
            y: p.y,
            theta: p.theta,
        });
        Ok(Self {
            params,
            seed: sc.seed.unwrap_or(1),
            duration: sc.duration.unwrap_or(20.0),
            controller: c,
            start,
        })
    }
}

/// Samples of one run at the telemetry rate.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    /// Bending angles as sensed, rad.
    pub angles: Vec<Vec<f64>>,
    /// Centroid as estimated by sensing (period-averaged heading).
    pub pose: Vec<Pose>,
}

/// One completed gait period under ILC.
#[derive(Debug, Clone)]
pub struct PeriodRow {
    pub period: u32,
    pub t_end: f64,
    pub stage: IlcStage,
    pub amp_pos: Vec<f64>,
    pub amp_neg: Vec<f64>,
    /// Duties in force during the period.
    pub duty_pos: Vec<f64>,
    pub duty_neg: Vec<f64>,
    pub desired: f64,
    /// Largest |amplitude − desired| / desired over the eight, learning periods only.
    pub max_rel_error: f64,
}

#[derive(Debug, Clone)]
pub struct IlcStudy {
    pub config: IlcStudyConfig,
    pub open: Trace,
    pub ilc: Trace,
    pub periods: Vec<PeriodRow>,
    /// Sim time of the observation period: (start, end).
    pub observation: (f64, f64),
    pub desired: f64,
    /// Max relative amplitude error in the 5th learning period.
    pub error_5th: Option<f64>,
    /// First learning period whose eight amplitudes are all within ±5 %.
    pub first_within_5pct: Option<usize>,
    /// |heading change| per metre travelled over the comparison window, rad/m.
    pub drift_open: f64,
    pub drift_ilc: f64,
    /// Sim time the drift comparison starts (end of the 5th learning period).
    pub drift_from: f64,
}

impl IlcStudy {
    pub fn drift_reduction(&self) -> f64 {
        if self.drift_open > 0.0 {
            1.0 - self.drift_ilc / self.drift_open
        } else {
            0.0
        }
    }
}

fn run(
    cfg: &IlcStudyConfig,
    law: Law,
    mut on_period: impl FnMut(&Harness, &srs_msgs::SnakeState),
) -> Result<Trace> {
    let mut h = Harness::new(
        cfg.params.clone(),
        cfg.seed,
        &cfg.controller,
        law,
        cfg.start,
    )?;
    let mut trace = Trace::default();
    let n = cfg.controller.gait.modules;
    let mut last_period = 0;
    h.run_until(cfg.duration, |h, tick| {
        if let Some(s) = tick.state {
            trace.t.push(tick.t);
            trace.angles.push(s.angle[..n].to_vec());
            trace.pose.push(Pose {
                x: s.pose.x,
                y: s.pose.y,
                theta: s.pose.theta,
            });
            if s.period != last_period {
                last_period = s.period;
                on_period(h, &s);
            }
        }
    })?;
    Ok(trace)
}

/// Heading change per metre between `from` and the end of a trace, from sensing's
/// period-averaged heading.
pub fn drift_per_metre(tr: &Trace, from: f64) -> f64 {
    let idx: Vec<usize> = (0..tr.t.len()).filter(|&i| tr.t[i] >= from).collect();
    if idx.len() < 2 {
        return 0.0;
    }
    let (mut turn, mut dist) = (0.0, 0.0);
    for w in idx.windows(2) {
        let (a, b) = (tr.pose[w[0]], tr.pose[w[1]]);
        turn += wrap_angle(b.theta - a.theta);
        dist += ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt();
    }
    if dist > 0.0 { turn.abs() / dist } else { 0.0 }
}

pub fn run_study(cfg: &IlcStudyConfig) -> Result<IlcStudy> {
    let n = cfg.controller.gait.modules;
    let open = run(cfg, Law::OpenLoop, |_, _| {})?;
    let mut periods: Vec<PeriodRow> = Vec::new();
    let mut prev_stage = IlcStage::OpenLoop;
    let mut observation = (0.0, 0.0);
    let mut duties = (
        vec![f64::from(cfg.controller.ilc.initial_duty); n],
        vec![f64::from(cfg.controller.ilc.initial_duty); n],
    );
    let ilc = run(cfg, Law::Ilc, |h, s| {
        let Some(stage) = h.controller().and_then(|c| c.ilc_stage()) else {
            return;
        };
        let cmd = h.controller().map(|c| c.command(0));
        let desired = cmd.map_or(0.0, |c| c.desired_pos[0].max(c.desired_neg[0]));
        if prev_stage == IlcStage::OpenLoop && stage == IlcStage::Observing {
            observation.0 = s.header.stamp_ns as f64 * 1e-9;
        }
        if prev_stage == IlcStage::Observing && stage == IlcStage::Learning {
            observation.1 = s.header.stamp_ns as f64 * 1e-9;
        }
        let learning_period = prev_stage == IlcStage::Learning;
        let amp_pos = s.amp_pos[..n].to_vec();
        let amp_neg = s.amp_neg[..n].to_vec();
        let max_rel_error = if learning_period && desired > 0.0 {
            amp_pos
                .iter()
                .chain(&amp_neg)
                .map(|a| (a - desired).abs() / desired)
                .fold(0.0, f64::max)
        } else {
            f64::NAN
        };
        if s.amplitudes_valid != 0 {
            periods.push(PeriodRow {
                period: s.period,
                t_end: s.header.stamp_ns as f64 * 1e-9,
                stage: prev_stage,
                amp_pos,
                amp_neg,
                duty_pos: duties.0.clone(),
                duty_neg: duties.1.clone(),
                desired,
                max_rel_error,
            });
        }
        if let Some(c) = cmd {
            duties = (c.duty_pos[..n].to_vec(), c.duty_neg[..n].to_vec());
        }
        prev_stage = stage;
    })?;
    let learning: Vec<&PeriodRow> = periods
        .iter()
        .filter(|p| p.stage == IlcStage::Learning)
        .collect();
    let desired = learning.first().map_or(0.0, |p| p.desired);
    let error_5th = learning.get(4).map(|p| p.max_rel_error);
    let first_within_5pct = learning
        .iter()
        .position(|p| p.max_rel_error <= 0.05)
        .map(|i| i + 1);
    let drift_from = learning.get(4).map_or(cfg.duration / 2.0, |p| p.t_end);
    Ok(IlcStudy {
        config: cfg.clone(),
        drift_open: drift_per_metre(&open, drift_from),
        drift_ilc: drift_per_metre(&ilc, drift_from),
        open,
        ilc,
        periods,
        observation,
        desired,
        error_5th,
        first_within_5pct,
        drift_from,
    })
}
