//! `srs sim` without the command line: the simulator open loop on a scenario's gait, sampled
//! at 60 Hz, what it did (a pure function of the sampled centroid path) and its CSV files.

use anyhow::{Result, bail};
use srs_scenario::Scenario;
use srs_sim::{GaitParams, MAX_MODULES, Pose, Sim, SimParams};
use std::fmt::Write as _;

/// What a run is asked beyond the scenario (each `None`: the scenario's).
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub seed: Option<u64>,
    pub duration: Option<f64>,
    pub frequency: Option<f64>,
    pub phi: Option<f64>,
    /// No fabrication variations (an ideal snake).
    pub ideal: bool,
}

/// One open-loop run to do.
#[derive(Debug, Clone)]
pub struct OpenLoop {
    pub params: SimParams,
    pub seed: u64,
    pub gait: GaitParams,
    pub start: Option<Pose>,
    pub duration: f64,
}

/// One sample: sim time, centroid pose, bending angles.
pub type Sample = (f64, Pose, [f64; MAX_MODULES]);

impl OpenLoop {
    /// The run of a scenario's `gait` (and start, seed, variation), with the overrides.
    pub fn new(
        sc: &Scenario,
        g: &srs_scenario::Gait,
        mut params: SimParams,
        o: &Overrides,
    ) -> Result<Self> {
        if o.ideal {
            params = params.with_variation(0.0, 0.0);
        } else if let Some(v) = &sc.variation {
            params = params.with_variation(v.chamber_gain, v.flow_rate);
        }
        let duration = o.duration.or(sc.duration).unwrap_or(20.0);
        if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
            bail!("--duration {duration}: must be in (0, 3600] s");
        }
        let modules = params.body.modules;
        let mut gait = GaitParams::bang_bang(
            modules,
            o.frequency.unwrap_or(g.frequency) as f32,
            g.phase_delay as f32,
        );
        gait.steering_offset = o.phi.unwrap_or(g.steering_offset) as f32;
        gait.duty_pos[..modules].fill(g.duty as f32);
        gait.duty_neg[..modules].fill(g.duty as f32);
        Ok(Self {
            params,
            seed: o.seed.or(sc.seed).unwrap_or(1),
            gait,
            start: sc.start.as_ref().map(|p| Pose {
                x: p.x,
                y: p.y,
                theta: p.theta,
            }),
            duration,
        })
    }

    /// Steps of 1 ms.
    pub const DT: f64 = 0.001;

    /// Steps of the run.
    pub fn steps(&self) -> u64 {
        (self.duration / Self::DT).round() as u64
    }

    /// Runs it with the trials' loop (the command every 50 ms), sampled from t = 0 every
    /// 1/60 s; `progress(steps done)` every 1000 steps.
    pub fn run(&self, progress: &mut dyn FnMut(u64)) -> Result<Vec<Sample>> {
        let mut sim = Sim::new(self.params.clone(), self.seed)?;
        if let Some(p) = self.start {
            sim.set_pose(p)?;
        }
        let record_every = (1.0 / 60.0 / Self::DT).round() as u64;
        let mut rows = vec![(sim.time(), sim.pose(), sim.bend_angles())];
        srs_sim::trial::run_open_loop(
            &mut sim,
            self.gait,
            self.duration,
            Self::DT,
            &mut |k, s| {
                let done = k + 1;
                if done % record_every == 0 {
                    rows.push((s.time(), s.pose(), s.bend_angles()));
                }
                if done % 1000 == 0 {
                    progress(done);
                }
            },
        )?;
        Ok(rows)
    }
}

fn csv(header: &str, rows: impl Iterator<Item = Vec<f64>>) -> String {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        let cells: Vec<String> = r.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(s, "{}", cells.join(","));
    }
    s
}

/// `path.csv`: the centroid over time.
pub fn path_csv(rows: &[Sample]) -> String {
    csv(
        "t_s,x_m,y_m,theta_rad",
        rows.iter().map(|(t, p, _)| vec![*t, p.x, p.y, p.theta]),
    )
}

/// `angles.csv`: the bending angles of `modules` modules over time.
pub fn angles_csv(rows: &[Sample], modules: usize) -> String {
    let header = std::iter::once("t_s".to_owned())
        .chain((0..modules).map(|i| format!("module{i}_rad")))
        .collect::<Vec<_>>()
        .join(",");
    csv(
        &header,
        rows.iter().map(|(t, _, b)| {
            std::iter::once(*t)
                .chain(b[..modules].iter().copied())
                .collect()
        }),
    )
}

/// The summary as `srs sim` prints it.
pub fn summary_table(s: &RunSummary) -> String {
    let per_m = if s.path_length > 0.0 {
        s.heading_change / s.path_length
    } else {
        0.0
    };
    let mut out = String::new();
    for (name, v) in [
        ("path length (m)", format!("{:.3}", s.path_length)),
        ("displacement (m)", format!("{:.3}", s.displacement)),
        ("mean speed (m/s)", format!("{:.3}", s.mean_speed)),
        ("heading change (rad)", format!("{:+.3}", s.heading_change)),
        ("heading drift (rad/m)", format!("{per_m:+.3}")),
    ] {
        let _ = writeln!(out, "{name:<22} {v:>10}");
    }
    out
}

/// What one open-loop run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    pub duration: f64,
    pub path_length: f64,
    pub displacement: f64,
    pub mean_speed: f64,
    pub heading_change: f64,
}

/// Path length, displacement, speed and heading change of a sampled centroid trajectory.
pub fn summarize(samples: &[(f64, Pose)]) -> RunSummary {
    let mut s = RunSummary {
        duration: 0.0,
        path_length: 0.0,
        displacement: 0.0,
        mean_speed: 0.0,
        heading_change: 0.0,
    };
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return s;
    };
    s.duration = last.0 - first.0;
    let mut turn = 0.0;
    for w in samples.windows(2) {
        let (a, b) = (w[0].1, w[1].1);
        s.path_length += ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt();
        turn += srs_msgs::wrap_angle(b.theta - a.theta);
    }
    s.displacement = ((last.1.x - first.1.x).powi(2) + (last.1.y - first.1.y).powi(2)).sqrt();
    s.mean_speed = if s.duration > 0.0 {
        s.path_length / s.duration
    } else {
        0.0
    };
    s.heading_change = turn;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_circle_is_measured() {
        // Radius 1, counter-clockwise from (1, 0) heading +y to (0, 1) heading -x, in 10 s.
        let samples: Vec<(f64, Pose)> = (0..=90)
            .map(|k| {
                let a = (k as f64).to_radians();
                let pose = Pose {
                    x: a.cos(),
                    y: a.sin(),
                    theta: a + std::f64::consts::FRAC_PI_2,
                };
                (k as f64 / 9.0, pose)
            })
            .collect();
        let s = summarize(&samples);
        assert!((s.duration - 10.0).abs() < 1e-12);
        assert!(
            (s.path_length - std::f64::consts::FRAC_PI_2).abs() < 1e-4,
            "{s:?}"
        );
        assert!((s.displacement - 2f64.sqrt()).abs() < 1e-12);
        assert!((s.heading_change - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((s.mean_speed - s.path_length / 10.0).abs() < 1e-12);
        assert_eq!(summarize(&[]).path_length, 0.0);
    }

    #[test]
    fn a_run_is_sampled_at_60_hz_from_t_0_and_written_with_its_header() {
        let sc = Scenario::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/ilc-straight.toml"
        )))
        .unwrap();
        let o = Overrides {
            duration: Some(0.5),
            ..Overrides::default()
        };
        let run = OpenLoop::new(&sc, sc.gait.as_ref().unwrap(), SimParams::default(), &o).unwrap();
        let mut progress = Vec::new();
        let rows = run.run(&mut |k| progress.push(k)).unwrap();
        // t = 0, then every 17 steps of 1 ms up to 0.5 s.
        assert_eq!(rows.len(), 1 + 500 / 17);
        assert_eq!(rows[0].0, 0.0);
        assert!((rows[1].0 - 0.017).abs() < 1e-9, "{}", rows[1].0);
        assert!(progress.is_empty(), "no 1000 steps in 0.5 s");
        let csv = path_csv(&rows);
        assert!(csv.starts_with("t_s,x_m,y_m,theta_rad\n0.000000,"), "{csv}");
        assert_eq!(csv.lines().count(), rows.len() + 1);
        let modules = run.params.body.modules;
        let angles = angles_csv(&rows, modules);
        assert!(angles.starts_with("t_s,module0_rad,"), "{angles}");
        let bad = Overrides {
            duration: Some(4000.0),
            ..Overrides::default()
        };
        let e = OpenLoop::new(&sc, sc.gait.as_ref().unwrap(), SimParams::default(), &bad);
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("must be in (0, 3600] s")
        );
    }
}
