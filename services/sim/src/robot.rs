//! The simulated robot as the base station sees it: gait commands applied exactly as the
//! robot's master controller would, telemetry and motion-capture frames as the robot and the
//! mocap system would send them. Shared by the `srs-sim` service and in-process studies, so both
//! see the same snake.

use crate::{GaitParams, MAX_MODULES, Sim, SimError};
use srs_msgs::{CapacityError, GaitCommand, MocapFrame, Telemetry};

/// A gait command as the robot applies it (Eq. 1 with the controller's duties).
pub fn gait_params(c: &GaitCommand) -> GaitParams {
    let n = (c.n_modules as usize).min(MAX_MODULES);
    let mut p = GaitParams::bang_bang(n.max(1), c.frequency as f32, c.phase_delay as f32);
    p.modules = n;
    p.steering_offset = c.phi as f32;
    for i in 0..n {
        p.duty_pos[i] = c.duty_pos[i] as f32;
        p.duty_neg[i] = c.duty_neg[i] as f32;
    }
    p.enabled = c.enable != 0;
    p
}

/// Applies a gait command at the sim's current time; a refused one does not re-arm the dead man.
pub fn apply_command(sim: &mut Sim, c: &GaitCommand) -> Result<(), SimError> {
    let now = sim.time();
    sim.set_command(gait_params(c), now)
}

/// One telemetry sample now: raw Hall readings (noisy, quantised), the angles the robot's own
/// calibration makes of them, valve duties, the gait clock and the dead-man state.
pub fn telemetry(sim: &mut Sim, snake: u16, cmd_seq: u64) -> Result<Telemetry, CapacityError> {
    let n = sim.modules();
    let sample = sim.sample_sensors();
    let cal = *sim.calibration();
    let duties = sim.valve_duties();
    let mut t = Telemetry::new(snake, n)?;
    for (i, &(a, b)) in duties.iter().enumerate().take(n) {
        t.raw[i] = sample.raw[i];
        t.angle[i] = cal.angle_from_counts(f64::from(sample.raw[i]));
        t.duty_a[i] = a;
        t.duty_b[i] = b;
    }
    t.gait_phase = sim.gait_output().phase * core::f64::consts::TAU;
    t.cmd_seq = cmd_seq;
    t.robot_time_ns = (sim.time() * 1e9) as u64;
    t.link_up = 1;
    t.vented = u8::from(sim.deadman_tripped());
    Ok(t)
}

/// One motion-capture frame now (marker noise included), markers head to tail.
pub fn mocap(sim: &mut Sim, snake: u16, frame: u64) -> Result<MocapFrame, CapacityError> {
    let f = sim.mocap_frame();
    let pts: Vec<[f64; 2]> = f.points[..f.count].iter().map(|p| [p.x, p.y]).collect();
    let mut m = MocapFrame::new(snake, &pts)?;
    m.frame = frame;
    Ok(m)
}
