//! `srs sim`: the simulator open loop, without IPC: centroid path and bending angles to CSV and
//! SVG, and a summary of how far and how straight the snake went.

use anyhow::{Context, Result, bail};
use clap::Args;
use srs_scenario::Scenario;
use srs_sim::SimParams;
use srs_studies::open_loop::{self, OpenLoop, Overrides};
use std::path::PathBuf;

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

pub fn run(a: &SimArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let Some(g) = sc.gait.as_ref() else {
        bail!(
            "scenario {}: `srs sim` needs a [gait] section (frequency, phase_delay, steering_offset, duty)",
            a.scenario.display()
        );
    };
    let overrides = Overrides {
        seed: a.seed,
        duration: a.duration,
        frequency: a.frequency,
        phi: a.phi,
        ideal: a.ideal,
    };
    let run = OpenLoop::new(&sc, g, sim_params(&a.params)?, &overrides)?;
    let (seed, duration, gait) = (run.seed, run.duration, run.gait);
    let modules = run.params.body.modules;
    crate::outfile::create_dir(&a.out)?;
    let bar = indicatif::ProgressBar::new(run.steps());
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("simulating {duration} s"));
    let rows = run.run(&mut |done| bar.set_position(done))?;
    bar.finish_and_clear();
    let summary = open_loop::summarize(&rows.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>());
    // The summary before the files: a full disk must not hide what the run did.
    println!(
        "srs sim: scenario {} seed {seed}, {:.2} Hz, phi {:+.2}, {duration} s",
        sc.name, gait.frequency_hz, gait.steering_offset
    );
    print!("{}", open_loop::summary_table(&summary));
    crate::outfile::write(&a.out.join("path.csv"), open_loop::path_csv(&rows))?;
    crate::outfile::write(
        &a.out.join("angles.csv"),
        open_loop::angles_csv(&rows, modules),
    )?;
    let svg = a.out.join("sim.svg");
    let panels = srs_plots::studies::sim(&rows, modules);
    crate::outfile::write_svg(&svg, srs_plots::svg((1400, 560), 1, 2, &panels))?;
    println!(
        "wrote {}, {}, {}",
        a.out.join("path.csv").display(),
        a.out.join("angles.csv").display(),
        svg.display()
    );
    Ok(())
}
