//! Steering calibration, paper §5.3 and Table 3: the ILC gait at each steering offset, and from
//! the recorded body positions the linear velocity, the radius of curvature of the centroid's
//! trajectory, and the bounding box: the radii that bound the body on the inside and the outside
//! of that trajectory, as distances from the centroid path to the left and to the right.

use crate::harness::{Harness, Law};
use anyhow::Result;
use srs_controller::ControllerConfig;
use srs_geom::{Circle, Point2, fit_circle, wrap_angle};
use srs_msgs::{Steering, TrackStatus};
use srs_sim::{Pose, SimParams};

/// Paper Table 3: (offset, speed m/s, left m, right m, radius m), left as the paper prints it
/// (negative = to the left).
pub const PAPER_TABLE3: [(f64, f64, f64, f64, f64); 7] = [
    (-0.3, 0.1471, -0.09, 0.055, -0.6727),
    (-0.2, 0.1489, -0.09, 0.06, -0.8445),
    (-0.1, 0.1696, -0.11, 0.08, -1.7707),
    (0.0, 0.1345, -0.1, 0.1, 4.467),
    (0.1, 0.1524, -0.08, 0.1, 1.8152),
    (0.2, 0.1082, -0.07, 0.1, 1.2532),
    (0.3, 0.1216, -0.06, 0.09, 0.7856),
];

#[derive(Debug, Clone)]
pub struct CalibrationConfig {
    pub params: SimParams,
    pub seed: u64,
    pub offsets: Vec<f64>,
    /// Gait and ILC (the navigation controller: 1.5 Hz, 0.7 rad).
    pub controller: ControllerConfig,
    /// Sim seconds before measuring (supply ramp, ILC convergence, turn established).
    pub settle: f64,
    /// Sim seconds measured.
    pub measure: f64,
}

impl CalibrationConfig {
    pub fn paper(params: SimParams, seed: u64) -> Self {
        let mut c = ControllerConfig::default();
        c.gait.frequency = 1.5;
        c.gait.phase_delay = core::f64::consts::FRAC_PI_2;
        c.gait.modules = params.body.modules;
        c.ilc.desired = Some(0.7);
        Self {
            params,
            seed,
            offsets: PAPER_TABLE3.iter().map(|r| r.0).collect(),
            controller: c,
            settle: 12.0,
            measure: 20.0,
        }
    }
}

/// One measured row (distances positive; radius signed, positive for a left turn).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Row {
    pub offset: f64,
    pub speed: f64,
    pub left: f64,
    pub right: f64,
    /// Signed radius of curvature, m; infinite when the fit finds no curvature.
    pub radius: f64,
}

/// Runs the calibration: one closed-loop run per offset. `progress(done, total)`.
pub fn calibrate(
    cfg: &CalibrationConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<Row>> {
    let mut rows = Vec::with_capacity(cfg.offsets.len());
    for (k, &phi) in cfg.offsets.iter().enumerate() {
        progress(k, cfg.offsets.len());
        let mut h = Harness::new(
            cfg.params.clone(),
            cfg.seed,
            &cfg.controller,
            Law::Ilc,
            Pose::default(),
        )?;
        let mut steer = Steering::default();
        steer.phi = phi;
        steer.status = TrackStatus::Tracking as u8;
        h.steer(&steer);
        let mut centroid: Vec<(f64, [f64; 2])> = Vec::new();
        let mut body: Vec<[f64; 2]> = Vec::new();
        let mut heading: Vec<f64> = Vec::new();
        let end = cfg.settle + cfg.measure;
        h.run_until(end, |h, tick| {
            if tick.t < cfg.settle {
                return;
            }
            if let Some(s) = tick.state {
                let m = h.sim.markers();
                let pts: Vec<[f64; 2]> = m.points[..m.count].iter().map(|p| [p.x, p.y]).collect();
                let n = pts.len() as f64;
                centroid.push((
                    tick.t,
                    [
                        pts.iter().map(|p| p[0]).sum::<f64>() / n,
                        pts.iter().map(|p| p[1]).sum::<f64>() / n,
                    ],
                ));
                body.extend(pts);
                heading.push(s.pose.theta);
            }
        })?;
        let dt = centroid.last().map_or(0.0, |c| c.0) - centroid.first().map_or(0.0, |c| c.0);
        // The centroid itself undulates; its period average is the trajectory (one period at 1.5 Hz
        // = 40 telemetry samples).
        let period = (cfg.params.sensors.telemetry_rate_hz / cfg.controller.gait.frequency)
            .round()
            .max(1.0) as usize;
        let smooth: Vec<[f64; 2]> = centroid
            .windows(period)
            .map(|w| {
                let n = w.len() as f64;
                [
                    w.iter().map(|c| c.1[0]).sum::<f64>() / n,
                    w.iter().map(|c| c.1[1]).sum::<f64>() / n,
                ]
            })
            .collect();
        let travelled: f64 = smooth
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .sum();
        let turn: f64 = heading.windows(2).map(|w| wrap_angle(w[1] - w[0])).sum();
        let speed = if dt > 0.0 { travelled / dt } else { 0.0 };
        let smooth_pts: Vec<Point2> = smooth.iter().map(|&p| p.into()).collect();
        let row = match fit_circle(&smooth_pts) {
            // A turn of less than ~20 degrees over the window cannot be told from a straight line.
            Some(Circle {
                center: c,
                radius: r,
            }) if turn.abs() > 0.35 => {
                let (mut r_in, mut r_out) = (f64::INFINITY, 0.0f64);
                for p in &body {
                    let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
                    r_in = r_in.min(d);
                    r_out = r_out.max(d);
                }
                let (inside, outside) = ((r - r_in).max(0.0), (r_out - r).max(0.0));
                // Turning left the centre, and so the inside, is on the left.
                let (left, right) = if turn > 0.0 {
                    (inside, outside)
                } else {
                    (outside, inside)
                };
                Row {
                    offset: phi,
                    speed,
                    left,
                    right,
                    radius: if turn > 0.0 { r } else { -r },
                }
            }
            _ => {
                // Straight: offsets from the line through the trajectory's ends.
                let (a, b) = (
                    smooth.first().copied().unwrap_or([0.0; 2]),
                    smooth.last().copied().unwrap_or([1.0, 0.0]),
                );
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len = (dx * dx + dy * dy).sqrt().max(1e-9);
                let (mut left, mut right) = (0.0f64, 0.0f64);
                for p in &body {
                    let side = ((p[0] - a[0]) * -dy + (p[1] - a[1]) * dx) / len;
                    left = left.max(side);
                    right = right.max(-side);
                }
                Row {
                    offset: phi,
                    speed,
                    left,
                    right,
                    radius: f64::INFINITY,
                }
            }
        };
        rows.push(row);
    }
    progress(cfg.offsets.len(), cfg.offsets.len());
    Ok(rows)
}

/// The table as `[[robot.calibration]]` rows of a scenario file (the planner's schema).
pub fn to_toml(rows: &[Row], note: &str) -> String {
    let mut s = format!(
        "# Steering calibration measured on the simulator ({note}).\n# Append to a scenario or pass with --calibration; distances in m, radius signed (+ = left).\n"
    );
    for r in rows {
        let radius = if r.radius.is_finite() {
            format!("{:.4}", r.radius)
        } else {
            "inf".into()
        };
        s.push_str(&format!(
            "\n[[robot.calibration]]\noffset = {:.2}\nspeed = {:.4}\nleft = {:.4}\nright = {:.4}\nradius = {radius}\n",
            r.offset, r.speed, r.left, r.right
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_fit_recovers_a_circle() {
        let pts: Vec<[f64; 2]> = (0..50)
            .map(|k| {
                let a = k as f64 * 0.05;
                [1.0 + 0.8 * a.cos(), -2.0 + 0.8 * a.sin()]
            })
            .collect();
        let pts: Vec<Point2> = pts.into_iter().map(Point2::from).collect();
        let Circle {
            center: c,
            radius: r,
        } = fit_circle(&pts).unwrap();
        assert!((c[0] - 1.0).abs() < 1e-9 && (c[1] + 2.0).abs() < 1e-9 && (r - 0.8).abs() < 1e-9);
        assert!(fit_circle(&pts[..2]).is_none());
    }

    #[test]
    fn the_gait_turns_the_way_phi_says() {
        let mut cfg = CalibrationConfig::paper(SimParams::default(), 1);
        cfg.offsets = vec![-0.3, 0.3];
        cfg.settle = 6.0;
        cfg.measure = 10.0;
        let rows = calibrate(&cfg, |_, _| {}).unwrap();
        assert!(rows[0].radius < 0.0 && rows[1].radius > 0.0, "{rows:?}");
        for r in &rows {
            assert!(
                r.speed > 0.05 && r.left > 0.0 && r.right > 0.0 && r.radius.abs() < 3.0,
                "{r:?}"
            );
        }
    }
}
