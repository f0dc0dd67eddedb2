//! `srs calibrate`: paper Table 3 measured on the simulator, written as the calibration table the
//! planner reads (`[[robot.calibration]]` rows).

use crate::sim_cmd::sim_params;
use anyhow::{Context, Result};
use clap::Args;
use srs_studies::calibration::{CalibrationConfig, calibrate, to_toml};
use std::path::PathBuf;

#[derive(Debug, Clone, Args)]
pub struct CalArgs {
    /// Where to write the calibration table.
    #[arg(long, default_value = "out/calibration.toml")]
    pub out: PathBuf,
    /// Simulator parameters (TOML; default: built in).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed of the fabrication variations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sim seconds measured per offset (after 12 s of settling).
    #[arg(long, default_value_t = 20.0, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
    pub measure: f64,
}

pub fn run(a: &CalArgs) -> Result<()> {
    anyhow::ensure!(
        a.measure.is_finite() && a.measure >= 3.0 && a.measure <= 600.0,
        "--measure {}: must be in [3, 600] s",
        a.measure
    );
    let mut cfg = CalibrationConfig::paper(sim_params(&a.params)?, a.seed);
    cfg.measure = a.measure;
    let bar = indicatif::ProgressBar::new(cfg.offsets.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("calibrating [{bar:30}] offset {pos}/{len}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let rows = calibrate(&cfg, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    print!("{}", srs_studies::table3::table(&rows, a.seed, a.measure));
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        crate::outfile::create_dir(dir)?;
    }
    crate::outfile::write(
        &a.out,
        to_toml(
            &rows,
            &format!("srs calibrate --seed {} --measure {}", a.seed, a.measure),
        ),
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "wrote {} (use it with `srs plan|navigate SCENARIO --calibration {}`)",
        a.out.display(),
        a.out.display()
    );
    Ok(())
}
