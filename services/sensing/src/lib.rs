//! Sensing (docs/algorithms.md#sensing-pose-heading-and-amplitudes, paper §2 and §4): the robot's
//! telemetry and the motion-capture markers become one [`SnakeState`]: bending angles through the
//! sensor calibration, the centroid pose with a heading averaged over one undulation, the speed,
//! and each module's positive and negative bending amplitude in the last completed gait period
//! (what the ILC learns from).
//!
//! Pure and deterministic: time comes from the message stamps, never from a clock.

use core::f64::consts::PI;
use srs_msgs::{MAX_MODULES, MocapFrame, Pose, SnakeState, Telemetry, wrap_angle};
use std::collections::VecDeque;

/// Where a module's bending angle comes from.
pub trait Calibration {
    /// Bending angle in rad (positive bends left) of `module` in this telemetry sample.
    fn angle(&self, module: usize, tel: &Telemetry) -> f64;
}

/// The angles the robot computed itself with its on-board calibration.
#[derive(Debug, Clone, Copy, Default)]
pub struct RobotAngles;

impl Calibration for RobotAngles {
    fn angle(&self, module: usize, tel: &Telemetry) -> f64 {
        tel.angle[module]
    }
}

/// The raw Hall readings through the sensor's calibration curve (the same for every module).
impl Calibration for srs_control::hall::HallCalibration {
    fn angle(&self, module: usize, tel: &Telemetry) -> f64 {
        self.angle_from_counts(f64::from(tel.raw[module]))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensingConfig {
    /// Heading and speed window before a gait period has been measured, s.
    pub default_window: f64,
    /// A mocap frame older than this (relative to the telemetry) leaves the pose invalid, s.
    pub pose_timeout: f64,
}

impl Default for SensingConfig {
    fn default() -> Self {
        Self {
            default_window: 1.0,
            pose_timeout: 0.5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensingError {
    #[error("telemetry seq {seq}: n_modules {got} exceeds {max}")]
    TooManyModules { seq: u64, got: usize, max: usize },
    #[error("telemetry seq {seq}: module {module} angle is not finite ({value})")]
    BadAngle { seq: u64, module: usize, value: f64 },
    #[error("telemetry seq {seq}: gait phase is not finite ({value})")]
    BadPhase { seq: u64, value: f64 },
    #[error("mocap seq {seq}: {n} markers; need at least 2 to see a heading")]
    TooFewMarkers { seq: u64, n: usize },
    #[error("mocap seq {seq}: marker {index} is not finite ({x}, {y})")]
    BadMarker {
        seq: u64,
        index: usize,
        x: f64,
        y: f64,
    },
}

/// Per-module extremes within the gait period under way.
#[derive(Debug, Clone, Copy)]
struct Extremes {
    max: [f64; MAX_MODULES],
    min: [f64; MAX_MODULES],
}

impl Extremes {
    const EMPTY: Self = Self {
        max: [f64::NEG_INFINITY; MAX_MODULES],
        min: [f64::INFINITY; MAX_MODULES],
    };
}

#[derive(Debug, Clone, Copy)]
struct BodySample {
    t: f64,
    centroid: [f64; 2],
    axis: [f64; 2],
}

/// The sensing state machine of one snake.
#[derive(Debug, Clone)]
pub struct Sensing<C: Calibration = RobotAngles> {
    cfg: SensingConfig,
    calibration: C,
    state: SnakeState,
    extremes: Extremes,
    /// Whether the period under way was seen from its start (a partial first period is not
    /// an ILC iteration).
    period_whole: bool,
    last_phase: Option<f64>,
    last_wrap_t: Option<f64>,
    period_len: Option<f64>,
    body: VecDeque<BodySample>,
    /// (time, windowed mean heading) over the last window, for the turn rate.
    means: VecDeque<(f64, f64)>,
    last_mocap_t: Option<f64>,
}

fn oldest_t(body: &VecDeque<BodySample>, now: f64) -> f64 {
    body.front().map_or(now, |b| b.t)
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl Sensing<RobotAngles> {
    /// Sensing that trusts the robot's own angles.
    pub fn new(cfg: SensingConfig) -> Self {
        Self::with_calibration(cfg, RobotAngles)
    }
}

impl<C: Calibration> Sensing<C> {
    /// Sensing that converts the raw sensor readings itself.
    pub fn with_calibration(cfg: SensingConfig, calibration: C) -> Self {
        Self {
            cfg,
            calibration,
            state: SnakeState::default(),
            extremes: Extremes::EMPTY,
            period_whole: false,
            last_phase: None,
            last_wrap_t: None,
            period_len: None,
            body: VecDeque::new(),
            means: VecDeque::new(),
            last_mocap_t: None,
        }
    }

    fn window(&self) -> f64 {
        self.period_len.unwrap_or(self.cfg.default_window)
    }

    /// Takes one mocap frame: centroid, body axis, and the period-averaged heading and speed.
    pub fn on_mocap(&mut self, m: &MocapFrame) -> Result<(), SensingError> {
        let pts = m.markers();
        let seq = m.header.seq;
        if pts.len() < 2 {
            return Err(SensingError::TooFewMarkers { seq, n: pts.len() });
        }
        if let Some((index, p)) = pts
            .iter()
            .enumerate()
            .find(|(_, p)| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(SensingError::BadMarker {
                seq,
                index,
                x: p[0],
                y: p[1],
            });
        }
        let mean = |s: &[[f64; 2]]| {
            let n = s.len() as f64;
            let (x, y) = s.iter().fold((0.0, 0.0), |a, p| (a.0 + p[0], a.1 + p[1]));
            [x / n, y / n]
        };
        let centroid = mean(pts);
        // Markers run head to tail: the axis points from the tail half to the head half.
        let half = pts.len() / 2;
        let head = mean(&pts[..half.max(1)]);
        let tail = mean(&pts[pts.len() - half.max(1)..]);
        let (dx, dy) = (head[0] - tail[0], head[1] - tail[1]);
        let norm = (dx * dx + dy * dy).sqrt();
        let axis = if norm > 1e-9 {
            [dx / norm, dy / norm]
        } else {
            self.body.back().map_or([1.0, 0.0], |b| b.axis)
        };
        let t = secs(m.header.stamp_ns);
        self.body.push_back(BodySample { t, centroid, axis });
        let window = self.window();
        while self.body.len() > 2 && self.body.front().is_some_and(|b| t - b.t > window) {
            self.body.pop_front();
        }
        // Circular mean of the axis over one undulation: the head's swing cancels out. On a
        // turn that mean lags by half a window; the change of the mean over the last window
        // gives the turn rate that brings the estimate forward to now.
        let (s, c) = self
            .body
            .iter()
            .fold((0.0, 0.0), |a, b| (a.0 + b.axis[1], a.1 + b.axis[0]));
        let mean = s.atan2(c);
        self.means.push_back((t, mean));
        while self.means.len() > 2 && self.means.get(1).is_some_and(|m| t - m.0 >= window) {
            self.means.pop_front();
        }
        let rate = match self.means.front() {
            Some(&(t0, m0)) if t - t0 >= 0.5 * window => wrap_angle(mean - m0) / (t - t0),
            _ => 0.0,
        };
        let t_mean = t - 0.5 * (t - oldest_t(&self.body, t));
        let oldest = self
            .body
            .front()
            .copied()
            .unwrap_or(BodySample { t, centroid, axis });
        let dt = t - oldest.t;
        self.state.speed = if dt > 1e-6 {
            let (ex, ey) = (
                centroid[0] - oldest.centroid[0],
                centroid[1] - oldest.centroid[1],
            );
            (ex * ex + ey * ey).sqrt() / dt
        } else {
            0.0
        };
        self.state.pose = Pose::new(
            centroid[0],
            centroid[1],
            wrap_angle(mean + rate * (t - t_mean)),
        );
        self.last_mocap_t = Some(t);
        Ok(())
    }

    /// Takes one telemetry sample and returns the state to publish.
    pub fn on_telemetry(&mut self, tel: &Telemetry) -> Result<SnakeState, SensingError> {
        let seq = tel.header.seq;
        let n = tel.n_modules as usize;
        if n > MAX_MODULES {
            return Err(SensingError::TooManyModules {
                seq,
                got: n,
                max: MAX_MODULES,
            });
        }
        if !tel.gait_phase.is_finite() {
            return Err(SensingError::BadPhase {
                seq,
                value: tel.gait_phase,
            });
        }
        let mut angle = [0.0; MAX_MODULES];
        for (i, a) in angle.iter_mut().enumerate().take(n) {
            *a = self.calibration.angle(i, tel);
            if !a.is_finite() {
                return Err(SensingError::BadAngle {
                    seq,
                    module: i,
                    value: *a,
                });
            }
        }
        let t = secs(tel.header.stamp_ns);
        let phase = tel.gait_phase.rem_euclid(2.0 * PI);
        // A wrap of the gait clock ends a period.
        let wrapped = self.last_phase.is_some_and(|p| phase < p - PI);
        if wrapped {
            if let Some(w) = self.last_wrap_t {
                self.period_len = Some(t - w);
            }
            self.last_wrap_t = Some(t);
            if self.period_whole && self.extremes.max[..n].iter().all(|v| v.is_finite()) {
                for i in 0..n {
                    self.state.amp_pos[i] = self.extremes.max[i].max(0.0);
                    self.state.amp_neg[i] = (-self.extremes.min[i]).max(0.0);
                }
                self.state.amplitudes_valid = 1;
            }
            self.state.period += 1;
            self.extremes = Extremes::EMPTY;
            self.period_whole = true;
        } else if self.last_phase.is_none() {
            // The first period counts only if the gait clock was just starting.
            self.period_whole = phase < 0.25;
        }
        self.last_phase = Some(phase);
        for (i, &a) in angle.iter().enumerate().take(n) {
            self.extremes.max[i] = self.extremes.max[i].max(a);
            self.extremes.min[i] = self.extremes.min[i].min(a);
        }
        self.state.header = tel.header;
        self.state.n_modules = n as u8;
        self.state.angle = angle;
        self.state.gait_phase = phase;
        self.state.pose_valid = u8::from(
            self.last_mocap_t
                .is_some_and(|m| (t - m).abs() <= self.cfg.pose_timeout),
        );
        Ok(self.state)
    }

    /// Gait period last measured from the telemetry clock, s.
    pub fn period_len(&self) -> Option<f64> {
        self.period_len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srs_msgs::Message;

    fn tel(t: f64, phase: f64, angles: &[f64]) -> Telemetry {
        let mut m = Telemetry::new(0, angles.len()).unwrap();
        m.header.stamp_ns = (t * 1e9) as u64;
        m.gait_phase = phase;
        m.angle[..angles.len()].copy_from_slice(angles);
        m
    }

    /// Module i bends as amp_i · sin(ωt − i·π/2), sampled at 60 Hz.
    fn run_gait(s: &mut Sensing, amps: &[(f64, f64)], freq: f64, seconds: f64) -> Vec<SnakeState> {
        let mut out = Vec::new();
        let mut k = 0;
        loop {
            let t = k as f64 / 60.0;
            if t > seconds {
                break;
            }
            let ph = 2.0 * PI * freq * t;
            let a: Vec<f64> = amps
                .iter()
                .enumerate()
                .map(|(i, (p, n))| {
                    let v = (ph - i as f64 * PI / 2.0).sin();
                    if v >= 0.0 { p * v } else { n * v }
                })
                .collect();
            out.push(s.on_telemetry(&tel(t, ph, &a)).unwrap());
            k += 1;
        }
        out
    }

    #[test]
    fn amplitudes_per_period_and_direction() {
        let mut s = Sensing::new(SensingConfig::default());
        let amps = [(0.7, 0.5), (0.6, 0.6), (0.4, 0.8), (0.7, 0.7)];
        let states = run_gait(&mut s, &amps, 1.0, 3.5);
        let last = states.last().unwrap();
        assert_eq!(last.period, 3);
        assert_eq!(last.amplitudes_valid, 1);
        for (i, (p, n)) in amps.iter().enumerate() {
            // 60 samples a period catch the peak within 1 − cos(π/60) ≈ 0.14 %.
            assert!(
                (last.amp_pos[i] - p).abs() < 0.003,
                "module {i}: {}",
                last.amp_pos[i]
            );
            assert!(
                (last.amp_neg[i] - n).abs() < 0.003,
                "module {i}: {}",
                last.amp_neg[i]
            );
        }
        assert!((s.period_len().unwrap() - 1.0).abs() < 0.02);
    }

    #[test]
    fn a_partial_first_period_is_not_an_iteration() {
        let mut s = Sensing::new(SensingConfig::default());
        // Joins mid-period: the first wrap ends a partial period.
        let first = s.on_telemetry(&tel(0.0, 4.0, &[0.1])).unwrap();
        assert_eq!(first.amplitudes_valid, 0);
        let after_wrap = s.on_telemetry(&tel(0.5, 0.1, &[0.2])).unwrap();
        assert_eq!(after_wrap.period, 1);
        assert_eq!(after_wrap.amplitudes_valid, 0);
    }

    #[test]
    fn heading_ignores_the_undulation() {
        let mut s = Sensing::new(SensingConfig::default());
        // A straight body moving along +x at 0.1 m/s whose axis swings ±0.5 rad at 1 Hz.
        for k in 0..240 {
            let t = k as f64 / 120.0;
            let swing = 0.5 * (2.0 * PI * t).sin();
            let c = [0.1 * t, 0.0];
            let pts: Vec<[f64; 2]> = (0..8)
                .map(|j| {
                    let d = 0.25 - j as f64 * (0.5 / 7.0);
                    [c[0] + d * swing.cos(), c[1] + d * swing.sin()]
                })
                .collect();
            let mut m = MocapFrame::new(0, &pts).unwrap();
            m.header.stamp_ns = (t * 1e9) as u64;
            s.on_mocap(&m).unwrap();
        }
        let st = s.on_telemetry(&tel(2.0, 0.0, &[0.0])).unwrap();
        assert!(st.pose.theta.abs() < 0.02, "heading {}", st.pose.theta);
        assert!((st.speed - 0.1).abs() < 0.005, "speed {}", st.speed);
        assert_eq!(st.pose_valid, 1);
        let stale = s.on_telemetry(&tel(3.0, 0.1, &[0.0])).unwrap();
        assert_eq!(stale.pose_valid, 0);
    }

    #[test]
    fn heading_keeps_up_on_a_turn() {
        let mut s = Sensing::new(SensingConfig::default());
        // Turning left at 0.15 rad/s while the axis swings ±0.5 rad at 1 Hz.
        let mut last_true = 0.0;
        for k in 0..360 {
            let t = k as f64 / 120.0;
            let heading = 0.15 * t;
            last_true = heading;
            let a = heading + 0.5 * (2.0 * PI * t).sin();
            let pts: Vec<[f64; 2]> = (0..8)
                .map(|j| {
                    let d = 0.25 - j as f64 * (0.5 / 7.0);
                    [d * a.cos(), d * a.sin()]
                })
                .collect();
            let mut m = MocapFrame::new(0, &pts).unwrap();
            m.header.stamp_ns = (t * 1e9) as u64;
            s.on_mocap(&m).unwrap();
        }
        let st = s.on_telemetry(&tel(3.0, 0.0, &[0.0])).unwrap();
        assert!(
            (st.pose.theta - last_true).abs() < 0.02,
            "heading {} vs {last_true}",
            st.pose.theta
        );
    }

    #[test]
    fn bad_input_is_named_and_changes_nothing() {
        let mut s = Sensing::new(SensingConfig::default());
        let good = s.on_telemetry(&tel(0.0, 0.0, &[0.3])).unwrap();
        let mut bad = tel(0.1, 0.5, &[f64::NAN]);
        bad.header.seq = 7;
        let e = s.on_telemetry(&bad).unwrap_err();
        assert_eq!(
            e.to_string(),
            "telemetry seq 7: module 0 angle is not finite (NaN)"
        );
        let mut many = Telemetry::zeroed();
        many.n_modules = 200;
        assert!(matches!(
            s.on_telemetry(&many),
            Err(SensingError::TooManyModules { .. })
        ));
        let m = MocapFrame::new(0, &[[0.0, f64::INFINITY], [1.0, 1.0]]).unwrap();
        assert!(matches!(
            s.on_mocap(&m),
            Err(SensingError::BadMarker { index: 0, .. })
        ));
        let again = s.on_telemetry(&tel(0.2, 0.6, &[0.3])).unwrap();
        assert_eq!(again.period, good.period);
    }

    struct Linear;
    impl Calibration for Linear {
        fn angle(&self, module: usize, tel: &Telemetry) -> f64 {
            (tel.raw[module] as f64 - 2048.0) / 1000.0 + module as f64
        }
    }

    #[test]
    fn calibration_converts_raw_readings() {
        let mut s = Sensing::with_calibration(SensingConfig::default(), Linear);
        let mut t = tel(0.0, 0.0, &[9.0, 9.0]);
        t.raw[0] = 2548;
        t.raw[1] = 2048;
        let st = s.on_telemetry(&t).unwrap();
        assert_eq!(&st.angle[..2], &[0.5, 1.0]);
    }
}
