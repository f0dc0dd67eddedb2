//! `srs sim`: the simulator open loop, without IPC: centroid path and bending angles to CSV and
//! SVG, and a summary of how far and how straight the snake went.

use crate::plot::{Panel, Series, write_svg};
use anyhow::{Context, Result, bail};
use clap::Args;
use srs_scenario::Scenario;
use srs_sim::{GaitParams, Pose, Sim, SimParams};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// Scenario with a [gait] section (and optionally start, seed, [variation]).
    #[arg(long, default_value = "deploy/scenarios/ilc-straight.toml")]
    pub scenario: PathBuf,
    /// Sim seconds (default: the scenario's duration, else 20).
    #[arg(long, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Output directory for CSV and SVG.
    #[arg(long, default_value = "out/sim")]
    pub out: PathBuf,
    /// Simulator parameters (TOML; default: built in).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed of variations and noise (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the gait frequency, Hz.
    #[arg(long, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
    pub frequency: Option<f64>,
    /// Override the steering offset φ.
    #[arg(long)]
    pub phi: Option<f64>,
    /// No fabrication variations (an ideal snake).
    #[arg(long)]
    pub ideal: bool,
}

pub fn sim_params(path: &Option<PathBuf>) -> Result<SimParams> {
    match path {
        Some(p) => {
            SimParams::load(p).with_context(|| format!("loading sim params {}", p.display()))
        }
        None => Ok(SimParams::default()),
    }
}

fn write_csv(path: &Path, header: &str, rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        let cells: Vec<String> = r.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(s, "{}", cells.join(","));
    }
    crate::outfile::write(path, s)
}

pub fn run(a: &SimArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let Some(g) = sc.gait.as_ref() else {
        bail!(
            "scenario {}: `srs sim` needs a [gait] section (frequency, phase_delay, steering_offset, duty)",
            a.scenario.display()
        );
    };
    let mut params = sim_params(&a.params)?;
    if a.ideal {
        params = params.with_variation(0.0, 0.0);
    } else if let Some(v) = &sc.variation {
        params = params.with_variation(v.chamber_gain, v.flow_rate);
    }
    let seed = a.seed.or(sc.seed).unwrap_or(1);
    let duration = a.duration.or(sc.duration).unwrap_or(20.0);
    if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
        bail!("--duration {duration}: must be in (0, 3600] s");
    }
    let modules = params.body.modules;
    let mut gait = GaitParams::bang_bang(
        modules,
        a.frequency.unwrap_or(g.frequency) as f32,
        g.phase_delay as f32,
    );
    gait.steering_offset = a.phi.unwrap_or(g.steering_offset) as f32;
    gait.duty_pos[..modules].fill(g.duty as f32);
    gait.duty_neg[..modules].fill(g.duty as f32);
    let mut sim = Sim::new(params, seed)?;
    if let Some(p) = &sc.start {
        sim.set_pose(Pose {
            x: p.x,
            y: p.y,
            theta: p.theta,
        })?;
    }
    crate::outfile::create_dir(&a.out)?;
    let dt: f64 = 0.001;
    let record_every = (1.0 / 60.0 / dt).round() as u64;
    let mut rows: Vec<(f64, Pose, [f64; srs_sim::MAX_MODULES])> =
        vec![(sim.time(), sim.pose(), sim.bend_angles())];
    let steps = (duration / dt).round() as u64;
    let bar = indicatif::ProgressBar::new(steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("simulating {duration} s"));
    // The trials' loop: the robot receives the command every 50 ms; the dead man needs one.
    srs_sim::trial::run_open_loop(&mut sim, gait, duration, dt, &mut |k, s| {
        let done = k + 1;
        if done % record_every == 0 {
            rows.push((s.time(), s.pose(), s.bend_angles()));
        }
        if done % 1000 == 0 {
            bar.set_position(done);
        }
    })?;
    bar.finish_and_clear();
    let summary =
        srs_studies::open_loop::summarize(&rows.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>());
    // The summary before the files: a full disk must not hide what the run did.
    println!(
        "srs sim: scenario {} seed {seed}, {:.2} Hz, phi {:+.2}, {duration} s",
        sc.name, gait.frequency_hz, gait.steering_offset
    );
    println!(
        "{:<22} {:>10}",
        "path length (m)",
        format!("{:.3}", summary.path_length)
    );
    println!(
        "{:<22} {:>10}",
        "displacement (m)",
        format!("{:.3}", summary.displacement)
    );
    println!(
        "{:<22} {:>10}",
        "mean speed (m/s)",
        format!("{:.3}", summary.mean_speed)
    );
    println!(
        "{:<22} {:>10}",
        "heading change (rad)",
        format!("{:+.3}", summary.heading_change)
    );
    let per_m = if summary.path_length > 0.0 {
        summary.heading_change / summary.path_length
    } else {
        0.0
    };
    println!(
        "{:<22} {:>10}",
        "heading drift (rad/m)",
        format!("{per_m:+.3}")
    );
    write_csv(
        &a.out.join("path.csv"),
        "t_s,x_m,y_m,theta_rad",
        rows.iter().map(|(t, p, _)| vec![*t, p.x, p.y, p.theta]),
    )?;
    let header = std::iter::once("t_s".to_owned())
        .chain((0..modules).map(|i| format!("module{i}_rad")))
        .collect::<Vec<_>>()
        .join(",");
    write_csv(
        &a.out.join("angles.csv"),
        &header,
        rows.iter().map(|(t, _, b)| {
            std::iter::once(*t)
                .chain(b[..modules].iter().copied())
                .collect()
        }),
    )?;
    let path_panel = Panel {
        title: "centroid path".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series: vec![Series::line(
            "centroid",
            rows.iter().map(|(_, p, _)| (p.x, p.y)).collect(),
        )],
        equal_aspect: true,
        ..Default::default()
    };
    let angle_panel = Panel {
        title: "bending angles".into(),
        x_label: "t (s)".into(),
        y_label: "angle (rad)".into(),
        series: (0..modules)
            .map(|i| {
                Series::line(
                    format!("module {}", i + 1),
                    rows.iter().map(|(t, _, b)| (*t, b[i])).collect(),
                )
            })
            .collect(),
        ..Default::default()
    };
    let svg = a.out.join("sim.svg");
    write_svg(&svg, (1400, 560), 1, 2, &[path_panel, angle_panel])?;
    println!(
        "wrote {}, {}, {}",
        a.out.join("path.csv").display(),
        a.out.join("angles.csv").display(),
        svg.display()
    );
    Ok(())
}
