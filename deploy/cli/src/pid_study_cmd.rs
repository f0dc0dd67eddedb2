//! `srs study ilc-vs-pid`: paper appendix Fig. A1 on the simulator — speed vs gait frequency under
//! ILC and PID over several seeded snakes, and the bending-angle MSE against the PID's sinusoid.
//! `--tune` runs the PID gain grid search instead (how the gains in `pid.toml` were chosen).

use crate::sim_cmd::sim_params;
use anyhow::{Context, Result, ensure};
use clap::{Args, ValueEnum};
use srs_scenario::Scenario;
use srs_studies::fig_a1;
use srs_studies::sweep::{
    GainsToml, PidAmplitude, SweepConfig, SweepResult, TuneConfig, load_controller_config,
    run_count, run_sweep, tune_pid,
};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AmplitudeArg {
    /// Track the amplitude the ILC chose for the same snake and frequency.
    Ilc,
    /// Track `pid.amplitude` of the config.
    Config,
}

#[derive(Debug, Clone, Args)]
pub struct CmdArgs {
    #[arg(long, default_value = "deploy/scenarios/ilc-straight.toml")]
    pub scenario: PathBuf,
    #[arg(long, default_value = "out/ilc-vs-pid")]
    pub out: PathBuf,
    /// Snakes (seeds) per frequency (default: the scenario's sweep.repeats).
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Controller settings ([gait], [ilc], [pid]).
    #[arg(long, default_value = "deploy/config/pid.toml")]
    pub pid_config: PathBuf,
    /// Simulator parameters (TOML; default: built in).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Gait periods skipped before measuring (ILC converging, PID settling).
    #[arg(long, default_value_t = 10)]
    pub settle_periods: u32,
    /// Whole gait periods measured.
    #[arg(long, default_value_t = 8)]
    pub measure_periods: u32,
    /// Reference amplitude of the PID.
    #[arg(long, value_enum, default_value_t = AmplitudeArg::Ilc)]
    pub pid_amplitude: AmplitudeArg,
    /// PID gains "kp,ki,kd" for every module, instead of the config's.
    #[arg(long, value_parser = parse_gains)]
    pub pid_gains: Option<GainsToml>,
    /// Grid-search the PID gains (mean MSE over 0.1/0.4/0.7/1.0 Hz, seed 1000) instead.
    #[arg(long)]
    pub tune: bool,
}

pub fn run(a: &CmdArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let controller = load_controller_config(&a.pid_config)?;
    let mut cfg = SweepConfig::from_scenario(&sc, sim_params(&a.params)?, controller)?;
    if let Some(r) = a.repeats {
        ensure!((1..=100).contains(&r), "--repeats {r}: must be in 1..=100");
        cfg.repeats = r;
    }
    ensure!(
        a.settle_periods >= 6,
        "--settle-periods {}: the ILC needs 6 (open loop, observation, learning)",
        a.settle_periods
    );
    ensure!(
        (1..=100).contains(&a.measure_periods),
        "--measure-periods {}: must be in 1..=100",
        a.measure_periods
    );
    cfg.settle_periods = a.settle_periods;
    cfg.measure_periods = a.measure_periods;
    cfg.pid_amplitude = match a.pid_amplitude {
        AmplitudeArg::Ilc => PidAmplitude::MatchIlc,
        AmplitudeArg::Config => PidAmplitude::Config,
    };
    if let Some(g) = a.pid_gains {
        cfg.controller.pid.gains = vec![g];
        cfg.validate()?;
    }
    crate::outfile::create_dir(&a.out)?;
    if a.tune {
        return tune(a, &cfg);
    }

    let pid_config = a.pid_config.display().to_string();
    print!("{}", fig_a1::header(&sc.name, &pid_config, &cfg));

    let bar = indicatif::ProgressBar::new(run_count(&cfg) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} runs ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let t0 = std::time::Instant::now();
    let res = run_sweep(&cfg, |done, _, what| {
        bar.set_message(what.to_string());
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    println!(
        "{} runs in {:.1} s wall\n",
        res.runs.len(),
        t0.elapsed().as_secs_f64()
    );

    println!("{}", fig_a1::speed_table(&res));
    println!("{}", fig_a1::mse_table(&res));
    print!("{}", fig_a1::notes(&res));
    write_outputs(a, &cfg, &res)
}

fn parse_gains(s: &str) -> Result<GainsToml, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [kp, ki, kd] if v.iter().all(|g| g.is_finite() && *g >= 0.0) => {
            Ok(GainsToml { kp, ki, kd })
        }
        _ => Err("expected kp,ki,kd: three finite gains >= 0".into()),
    }
}

fn write_outputs(a: &CmdArgs, cfg: &SweepConfig, res: &SweepResult) -> Result<()> {
    let sweep_csv = a.out.join("sweep.csv");
    crate::outfile::write(&sweep_csv, fig_a1::sweep_csv(res))?;

    let runs_csv = a.out.join("runs.csv");
    crate::outfile::write(&runs_csv, fig_a1::runs_csv(res))?;

    let traces_csv = a.out.join("traces.csv");
    crate::outfile::write(&traces_csv, fig_a1::traces_csv(res))?;

    let panels = srs_plots::studies::fig_a1(res, &cfg.trace_frequencies, cfg.trace_module);
    let svg = a.out.join("fig-a1.svg");
    let size = (600 * panels.len() as u32, 500);
    crate::outfile::write_svg(&svg, srs_plots::svg(size, 1, panels.len(), &panels))?;
    println!(
        "\nwrote {}, {}, {}, {}",
        sweep_csv.display(),
        runs_csv.display(),
        traces_csv.display(),
        svg.display()
    );
    Ok(())
}

fn tune(a: &CmdArgs, cfg: &SweepConfig) -> Result<()> {
    let t = TuneConfig::default();
    let total = t.kp.len() * t.ki.len() * t.kd.len();
    println!(
        "PID gain grid search: {total} gain sets × {:?} Hz, seed {}, skip {} / measure {} periods, score = mean MSE",
        t.frequencies, t.seed, cfg.settle_periods, cfg.measure_periods
    );
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("[{bar:40}] {pos}/{len} gain sets ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let rows = tune_pid(cfg, &t, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let (table, csv) = fig_a1::tune_report(&t, &rows);
    print!("{table}");
    let path = a.out.join("tune.csv");
    crate::outfile::write(&path, csv)?;
    println!("(best 15 of {total}; all in {})", path.display());
    Ok(())
}
