//! `srs study …`: the commands that reproduce the paper's figures on the simulator.

use crate::outcome::{Outcome, STUDY_EXIT, positive};
use crate::plot::{Panel, Series, write_svg};
use crate::sim_cmd::sim_params;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use srs_scenario::Scenario;
use srs_studies::ilc_study::{IlcStudyConfig, run_study};
use std::fmt::Write as _;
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
    let mut head = format!(
        "{:>6} {:>7} {:>10} {:>9}",
        "period", "t_end", "stage", "max err%"
    );
    for i in 0..n {
        let _ = write!(head, "  A+{i}    A-{i}  ");
    }
    println!("{head}");
    let mut csv = String::from("period,t_end_s,stage,max_rel_error,desired_rad");
    for i in 0..n {
        let _ = write!(
            csv,
            ",amp_pos{i}_rad,amp_neg{i}_rad,duty_pos{i},duty_neg{i}"
        );
    }
    csv.push('\n');
    for p in &st.periods {
        let mut line = format!(
            "{:>6} {:>7.2} {:>10} {:>9}",
            p.period,
            p.t_end,
            format!("{:?}", p.stage).to_lowercase(),
            if p.max_rel_error.is_finite() {
                format!("{:.1}", p.max_rel_error * 100.0)
            } else {
                "-".into()
            }
        );
        let _ = write!(
            csv,
            "{},{:.4},{:?},{:.5},{:.5}",
            p.period, p.t_end, p.stage, p.max_rel_error, p.desired
        );
        for i in 0..n {
            let _ = write!(line, " {:.3} {:.3}", p.amp_pos[i], p.amp_neg[i]);
            let _ = write!(
                csv,
                ",{:.5},{:.5},{:.5},{:.5}",
                p.amp_pos[i], p.amp_neg[i], p.duty_pos[i], p.duty_neg[i]
            );
        }
        csv.push('\n');
        println!("{line}");
    }
    crate::outfile::write(&a.out.join("periods.csv"), csv)?;
    let mut trace = String::from("t_s,run");
    for i in 0..n {
        let _ = write!(trace, ",angle{i}_rad");
    }
    trace.push_str(",x_m,y_m,theta_rad\n");
    for (name, tr) in [("open", &st.open), ("ilc", &st.ilc)] {
        for k in 0..tr.t.len() {
            let _ = write!(trace, "{:.4},{name}", tr.t[k]);
            for v in &tr.angles[k] {
                let _ = write!(trace, ",{v:.5}");
            }
            let p = tr.pose[k];
            let _ = writeln!(trace, ",{:.5},{:.5},{:.5}", p.x, p.y, p.theta);
        }
    }
    crate::outfile::write(&a.out.join("trace.csv"), trace)?;

    let amplitudes_ok = st.error_5th.is_some_and(|e| e <= 0.05);
    let drift_ok = st.drift_reduction() >= 0.8;
    let e5 = st
        .error_5th
        .map_or("n/a".into(), |e| format!("{:.1} %", e * 100.0));
    let within = st
        .first_within_5pct
        .map_or("never".into(), |k| format!("learning period {k}"));
    println!();
    println!("{:<46} {:>14} {:>10}", "target", "measured", "met");
    println!(
        "{:<46} {:>14} {:>10}",
        "8 amplitudes within ±5 % by 5th learning period",
        e5,
        yes(amplitudes_ok)
    );
    println!("{:<46} {:>14}", "first learning period within ±5 %", within);
    println!(
        "{:<46} {:>14}",
        format!(
            "heading drift open loop (rad/m, t ≥ {:.1} s)",
            st.drift_from
        ),
        format!("{:.4}", st.drift_open)
    );
    println!(
        "{:<46} {:>14}",
        "heading drift ILC (rad/m)",
        format!("{:.4}", st.drift_ilc)
    );
    println!(
        "{:<46} {:>14} {:>10}",
        "drift reduction (≥ 80 %)",
        format!("{:.1} %", st.drift_reduction() * 100.0),
        yes(drift_ok)
    );

    let t_end = cfg.duration;
    let mut angle_series: Vec<Series> = (0..n)
        .map(|i| {
            Series::line(
                format!("module {}", i + 1),
                st.ilc
                    .t
                    .iter()
                    .zip(&st.ilc.angles)
                    .map(|(t, a)| (*t, a[i]))
                    .collect(),
            )
        })
        .collect();
    angle_series.push(Series::dashed(
        "desired",
        vec![(st.observation.1, st.desired), (t_end, st.desired)],
    ));
    angle_series.push(Series::dashed(
        "",
        vec![(st.observation.1, -st.desired), (t_end, -st.desired)],
    ));
    let angles = Panel {
        title: "A: bending angles under ILC (observation period between the pink lines)".into(),
        x_label: "t (s)".into(),
        y_label: "bending angle (rad)".into(),
        series: angle_series,
        vlines: vec![st.observation.0, st.observation.1],
        ..Default::default()
    };
    let paths = Panel {
        title: "B: centroid, open loop vs ILC (same seed)".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series: vec![
            Series::line(
                "open loop",
                st.open.pose.iter().map(|p| (p.x, p.y)).collect(),
            ),
            Series::line("ILC", st.ilc.pose.iter().map(|p| (p.x, p.y)).collect()),
        ],
        equal_aspect: true,
        ..Default::default()
    };
    let svg = a.out.join("fig4.svg");
    write_svg(&svg, (1500, 600), 1, 2, &[angles, paths])?;
    println!(
        "\nwrote {}, {}, {}",
        a.out.join("periods.csv").display(),
        a.out.join("trace.csv").display(),
        svg.display()
    );
    let mut missed = Vec::new();
    if !amplitudes_ok {
        missed.push(format!(
            "amplitudes within ±5 % by the 5th learning period ({e5})"
        ));
    }
    if !drift_ok {
        missed.push(format!(
            "drift reduction ≥ 80 % ({:.1} %)",
            st.drift_reduction() * 100.0
        ));
    }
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

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "NO" }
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
