//! `srs calibrate`: paper Table 3 measured on the simulator, written as the calibration table the
//! planner reads (`[[robot.calibration]]` rows).

use crate::sim_cmd::sim_params;
use anyhow::{Context, Result};
use clap::Args;
use srs_studies::calibration::{CalibrationConfig, PAPER_TABLE3, calibrate, to_toml};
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

fn within(ours: f64, paper: f64, tol: f64) -> bool {
    ours.is_finite() && paper.is_finite() && ((ours - paper) / paper).abs() <= tol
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
    println!(
        "Steering calibration on the simulator (ILC at 1.5 Hz, 0.7 rad; seed {}, {} s per offset) beside paper Table 3",
        a.seed, a.measure
    );
    println!(
        "{:>6} | {:>8} {:>8} {:>4} | {:>7} {:>7} | {:>7} {:>7} | {:>8} {:>8} {:>4}",
        "phi",
        "v sim",
        "v paper",
        "±30",
        "L sim",
        "L paper",
        "R sim",
        "R paper",
        "rad sim",
        "rad pap",
        "±30"
    );
    let (mut v_ok, mut r_ok, mut r_n) = (0, 0, 0);
    for (r, p) in rows.iter().zip(PAPER_TABLE3.iter()) {
        let v_in = within(r.speed, p.1, 0.3);
        let curved = r.offset != 0.0;
        let r_in = curved && within(r.radius, p.4, 0.3);
        v_ok += usize::from(v_in);
        if curved {
            r_n += 1;
            r_ok += usize::from(r_in);
        }
        let rad = if r.radius.is_finite() {
            format!("{:+.3}", r.radius)
        } else {
            "straight".into()
        };
        println!(
            "{:>+6.1} | {:>8.4} {:>8.4} {:>4} | {:>7.3} {:>7.3} | {:>7.3} {:>7.3} | {:>8} {:>+8.3} {:>4}",
            r.offset,
            r.speed,
            p.1,
            if v_in { "yes" } else { "NO" },
            r.left,
            -p.2,
            r.right,
            p.3,
            rad,
            p.4,
            if !curved {
                "-"
            } else if r_in {
                "yes"
            } else {
                "NO"
            }
        );
    }
    println!(
        "speeds within ±30 % of the paper: {v_ok}/{}; radii within ±30 %: {r_ok}/{r_n} (the paper's 0-offset radius, 4.47 m, is its rig's bias)",
        rows.len()
    );
    println!(
        "L, R: bounding-box distances left and right of the centroid path (paper prints left as negative)."
    );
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
