//! Open-loop calibration trials (speed, radius of curvature, body width),
//! the simulated counterpart of paper Table 3.

use srs_control::GaitParams;

use crate::{Sim, SimError, SimParams};

/// What one trial measured, over whole gait periods after the settling time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialResult {
    /// Mean centroid speed along its path [m/s].
    pub speed_m_s: f64,
    /// Displacement of the centroid along the initial heading over the run [m]
    /// (positive: head first).
    pub forward_m: f64,
    /// Heading change over the measured periods [rad], counter-clockwise positive.
    pub heading_change_rad: f64,
    /// Signed radius of curvature of the centroid path [m]: path length over
    /// heading change, positive for a left (counter-clockwise) turn; infinite if straight.
    pub radius_m: f64,
    /// Farthest body point to the left / right of the centroid's heading line [m].
    pub left_m: f64,
    pub right_m: f64,
    /// Measured duration [s].
    pub measured_s: f64,
}

/// How often a trial sends the command again when it has not changed, s (the dead man's
/// timeout is 250 ms).
pub const COMMAND_REFRESH_S: f64 = 0.05;

/// Runs `gait` open loop from rest for `settle_s`, then measures over about
/// `measure_s` (rounded down to whole periods, at least one) with step `dt`.
/// The command is refreshed every 50 ms so the dead man stays armed.
pub fn run_trial(
    params: &SimParams,
    seed: u64,
    gait: GaitParams,
    settle_s: f64,
    measure_s: f64,
    dt: f64,
) -> Result<TrialResult, SimError> {
    run_trial_with(params, seed, gait, settle_s, measure_s, dt, &mut |_, _| {})
}

/// [`run_trial`] with a controller: `control(sim, gait)` runs after every
/// step and may change the command (e.g. ILC duties); a changed command is
/// sent at once, an unchanged one every 50 ms.
pub fn run_trial_with(
    params: &SimParams,
    seed: u64,
    mut gait: GaitParams,
    settle_s: f64,
    measure_s: f64,
    dt: f64,
    control: &mut dyn FnMut(&Sim, &mut GaitParams),
) -> Result<TrialResult, SimError> {
    let mut sim = Sim::new(params.clone(), seed)?;
    // Below 0.01 Hz a "whole period" would be minutes of settling per sample.
    if gait.frequency_hz > 0.0 && gait.frequency_hz < 0.01 {
        return Err(SimError::Param {
            name: "trial gait frequency",
            value: f64::from(gait.frequency_hz),
            why: "must be 0 or >= 0.01 Hz",
        });
    }
    let period = if gait.frequency_hz > 0.0 {
        1.0 / f64::from(gait.frequency_hz)
    } else {
        1.0
    };
    if !(settle_s.is_finite() && settle_s >= 0.0 && measure_s.is_finite() && measure_s >= 0.0) {
        return Err(SimError::Param {
            name: "trial duration",
            value: settle_s + measure_s,
            why: "must be finite and >= 0",
        });
    }
    let periods = (measure_s / period).floor().max(1.0) as usize;
    let refresh = COMMAND_REFRESH_S;
    let mut next_cmd = 0.0;
    sim.set_command(gait, 0.0)?;
    // Settle to a period boundary so samples are taken at one gait phase.
    let settle = (settle_s / period).ceil() * period;
    run(
        &mut sim,
        &mut gait,
        settle,
        dt,
        &mut next_cmd,
        refresh,
        control,
        &mut |_, _| {},
    )?;
    let start = sim.pose();
    let (mut left, mut right) = (0.0f64, 0.0f64);
    let mut path = 0.0;
    let mut heading = 0.0;
    let mut prev = start;
    for _ in 0..periods {
        let mut probe = |k: u64, s: &Sim| {
            // Probing every step would dominate the cost; 10 ms resolves the body sweep.
            if !k.is_multiple_of(10) {
                return;
            }
            let p = s.pose();
            let (sn, cs) = p.theta.sin_cos();
            for q in s.body_points() {
                let lateral = -(q.x - p.x) * sn + (q.y - p.y) * cs;
                left = left.max(lateral);
                right = right.max(-lateral);
            }
        };
        run(
            &mut sim,
            &mut gait,
            period,
            dt,
            &mut next_cmd,
            refresh,
            control,
            &mut probe,
        )?;
        let now = sim.pose();
        path += (now.x - prev.x).hypot(now.y - prev.y);
        heading += srs_geom::wrap_angle(now.theta - prev.theta);
        prev = now;
    }
    let measured = periods as f64 * period;
    let (s0, c0) = start.theta.sin_cos();
    let forward = (prev.x - start.x) * c0 + (prev.y - start.y) * s0;
    let radius = if heading.abs() < 1e-9 {
        f64::INFINITY
    } else {
        path / heading
    };
    Ok(TrialResult {
        speed_m_s: path / measured,
        forward_m: forward,
        heading_change_rad: heading,
        radius_m: radius,
        left_m: left,
        right_m: right,
        measured_s: measured,
    })
}

/// Drives `sim` open loop with `gait` for `duration` in steps of `dt`, the command refreshed
/// every 50 ms as in a trial (so the dead man stays armed); `probe(k, sim)` runs after step `k`
/// (0-based). `srs sim` records its path and angles with it.
pub fn run_open_loop(
    sim: &mut Sim,
    mut gait: GaitParams,
    duration: f64,
    dt: f64,
    probe: &mut dyn FnMut(u64, &Sim),
) -> Result<(), SimError> {
    let mut next_cmd = sim.time();
    run(
        sim,
        &mut gait,
        duration,
        dt,
        &mut next_cmd,
        COMMAND_REFRESH_S,
        &mut |_, _| {},
        probe,
    )
}

#[allow(clippy::too_many_arguments)]
fn run(
    sim: &mut Sim,
    gait: &mut GaitParams,
    duration: f64,
    dt: f64,
    next_cmd: &mut f64,
    refresh: f64,
    control: &mut dyn FnMut(&Sim, &mut GaitParams),
    probe: &mut dyn FnMut(u64, &Sim),
) -> Result<(), SimError> {
    let steps = (duration / dt).round().max(0.0) as u64;
    for k in 0..steps {
        if sim.time() >= *next_cmd {
            sim.set_command(*gait, sim.time())?;
            *next_cmd += refresh;
        }
        sim.step(dt)?;
        let before = *gait;
        control(sim, gait);
        if *gait != before {
            sim.set_command(*gait, sim.time())?;
        }
        probe(k, sim);
    }
    Ok(())
}
