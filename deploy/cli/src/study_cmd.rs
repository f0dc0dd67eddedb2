//! `srs study …`: the commands that reproduce the paper's figures on the simulator.

use crate::outcome::{Outcome, STUDY_EXIT, positive};
use crate::sim_cmd::sim_params;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use srs_scenario::Scenario;
use srs_studies::ilc_report;
use srs_studies::ilc_study::{IlcStudyConfig, run_study};
use std::path::PathBuf;

#[derive(Debug, Clone, Subcommand)]
pub enum Study {
    /// Paper Fig. 4: straight gait open loop vs ILC (amplitudes, observation window, paths).
    #[command(after_help = STUDY_EXIT)]
    IlcStraight(IlcArgs),
    /// Paper Fig. A1: speed vs gait frequency, ILC vs PID, repeats, bending-angle MSE.
    #[command(after_help = STUDY_EXIT)]
    IlcVsPid(crate::pid_study_cmd::CmdArgs),
    /// Paper Fig. 7-8: planner success rate and time vs number of obstacles.
    #[command(after_help = STUDY_EXIT)]
    Fig7(crate::fig7_cmd::CmdArgs),
}

#[derive(Debug, Clone, Args)]
pub struct IlcArgs {
    #[arg(long, default_value = "deploy/scenarios/ilc-straight.toml")]
    pub scenario: PathBuf,
    #[arg(long, default_value = "out/ilc-straight")]
    pub out: PathBuf,
    /// Simulator parameters (TOML; default: built in).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sim seconds (default: the scenario's).
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    pub duration: Option<f64>,
}

pub fn run(s: &Study) -> Result<()> {
    match s {
        Study::IlcStraight(a) => ilc_straight(a),
        Study::IlcVsPid(a) => crate::pid_study_cmd::run(a),
        Study::Fig7(a) => crate::fig7_cmd::run(a),
    }
}

fn ilc_straight(a: &IlcArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let mut cfg = IlcStudyConfig::from_scenario(&sc, sim_params(&a.params)?)?;
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if let Some(d) = a.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0 && d <= 600.0,
            "--duration {d}: must be in (0, 600] s"
        );
        cfg.duration = d;
    }
    let st = run_study(&cfg)?;
    let n = cfg.controller.gait.modules;
    crate::outfile::create_dir(&a.out)?;

    println!(
        "ILC straight gait (paper Fig. 4): scenario {}, seed {}, {:.2} Hz, k = {}, {} s",
        sc.name, cfg.seed, cfg.controller.gait.frequency, cfg.controller.ilc.gain, cfg.duration
    );
    println!(
        "observation period {:.2}–{:.2} s, desired amplitude {:.3} rad (smallest observed)",
        st.observation.0, st.observation.1, st.desired
    );
    let (table, csv) = ilc_report::periods(&st, n);
    print!("{table}");
    crate::outfile::write(&a.out.join("periods.csv"), csv)?;
    let trace = ilc_report::trace_csv(&st, n);
    crate::outfile::write(&a.out.join("trace.csv"), trace)?;

    let (checks, missed) = ilc_report::checks(&st);
    print!("{checks}");
    let svg = a.out.join("fig4.svg");
    let panels = srs_plots::studies::fig4(&st, n, cfg.duration);
    crate::outfile::write_svg(&svg, srs_plots::svg((1500, 600), 1, 2, &panels))?;
    println!(
        "\nwrote {}, {}, {}",
        a.out.join("periods.csv").display(),
        a.out.join("trace.csv").display(),
        svg.display()
    );
    if missed.is_empty() {
        Ok(())
    } else {
        Err(Outcome::missed(format!(
            "ilc-straight did not reproduce Fig. 4: {}",
            missed.join("; ")
        ))
        .into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outcome::Code;

    fn args(duration: f64, tag: &str) -> IlcArgs {
        IlcArgs {
            scenario: concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../scenarios/ilc-straight.toml"
            )
            .into(),
            out: std::env::temp_dir().join(format!("srs-ilc-{tag}-{}", std::process::id())),
            params: None,
            seed: None,
            duration: Some(duration),
        }
    }

    #[test]
    fn ilc_straight_misses_when_a_check_fails_and_passes_when_they_hold() {
        // 6 s ends before the 5th learning period: the amplitude check cannot pass.
        let a = args(6.0, "short");
        let e = ilc_straight(&a).unwrap_err();
        let o = e
            .downcast_ref::<Outcome>()
            .expect("an outcome, not an error");
        assert_eq!(o.code, Code::Missed);
        assert!(
            o.reason
                .starts_with("ilc-straight did not reproduce Fig. 4: amplitudes within ±5 %"),
            "{o}"
        );
        assert!(
            a.out.join("periods.csv").is_file(),
            "outputs are still written"
        );
        std::fs::remove_dir_all(&a.out).unwrap();
        let a = args(20.0, "full");
        ilc_straight(&a).unwrap();
        std::fs::remove_dir_all(&a.out).unwrap();
    }
}
