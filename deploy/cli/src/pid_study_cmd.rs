//! `srs study ilc-vs-pid`: paper appendix Fig. A1 on the simulator — speed vs gait frequency under
//! ILC and PID over several seeded snakes, and the bending-angle MSE against the PID's sinusoid.
//! `--tune` runs the PID gain grid search instead (how the gains in `pid.toml` were chosen).

use crate::plot::{Panel, Series, write_svg};
use crate::sim_cmd::sim_params;
use anyhow::{Context, Result, ensure};
use clap::{Args, ValueEnum};
use srs_scenario::Scenario;
use srs_studies::harness::Law;
use srs_studies::sweep::{
    AngleTrace, GainsToml, PidAmplitude, RunResult, Stats, SweepConfig, SweepResult, TuneConfig,
    load_controller_config, run_count, run_sweep, tune_pid,
};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Paper Fig. A1B, mean squared error against the sinusoid, deg²: (f, ILC, PID).
const PAPER_MSE: [(f64, f64, f64); 2] = [(0.1, 108.13, 32.90), (1.0, 24.64, 83.52)];

const ILC_RGB: (u8, u8, u8) = (31, 119, 180);
const PID_RGB: (u8, u8, u8) = (214, 39, 40);
const REF_RGB: (u8, u8, u8) = (0, 0, 0);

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

    let gains: Vec<String> = cfg
        .controller
        .pid
        .gains
        .iter()
        .map(|g| format!("kp {} ki {} kd {}", g.kp, g.ki, g.kd))
        .collect();
    println!(
        "ILC vs PID (paper Fig. A1): scenario {}, {} frequencies, phase delay {:.3} rad, {} seeds ({}..), ILC k = {}",
        sc.name,
        cfg.frequencies.len(),
        cfg.phase_delay,
        cfg.repeats,
        cfg.base_seed,
        cfg.controller.ilc.gain
    );
    println!(
        "PID gains ({}): {}; amplitude: {}",
        a.pid_config.display(),
        gains.join(" | "),
        match cfg.pid_amplitude {
            PidAmplitude::MatchIlc => "the ILC's for the same snake and frequency".to_string(),
            PidAmplitude::Config => format!("{} rad", cfg.controller.pid.amplitude),
        }
    );
    println!(
        "window: skip {} periods, measure {} whole periods (speed: centroid path sampled once per period)",
        cfg.settle_periods, cfg.measure_periods
    );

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

    print_speed_table(&res);
    println!();
    print_mse_table(&res);
    println!();
    print_notes(&res);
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

fn pm(s: &Stats, prec: usize) -> String {
    format!("{:.prec$} ± {:.prec$}", s.mean, s.sd)
}

fn print_speed_table(res: &SweepResult) {
    println!("speed vs gait frequency (m/s, mean ± sd over the seeds)");
    println!(
        "{:>6}  {:>17}  {:>17}  {:>7}  {:>7}  {:>13}  {:>13}",
        "f [Hz]", "ILC", "PID", "ILC/PID", "A [rad]", "A1 ILC / PID", "A3 ILC / PID"
    );
    for r in &res.rows {
        println!(
            "{:>6.1}  {:>17}  {:>17}  {:>7.2}  {:>7.3}  {:>6.3} {:>6.3}  {:>6.3} {:>6.3}",
            r.frequency,
            pm(&r.ilc_speed, 4),
            pm(&r.pid_speed, 4),
            r.ilc_speed.mean / r.pid_speed.mean,
            r.ilc_amplitude.mean,
            r.ilc_fundamental.mean,
            r.pid_fundamental.mean,
            r.ilc_third.mean,
            r.pid_third.mean
        );
    }
    println!(
        "A: reference amplitude (the ILC's desired one; the PID tracks it unless --pid-amplitude \
         config); A1, A3: amplitude of the bend's 1st and 3rd harmonic, rad"
    );
}

fn print_mse_table(res: &SweepResult) {
    println!("bending-angle MSE against A·sin(ψ_i), deg², mean ± sd over seeds (all modules)");
    println!(
        "{:>6} {:>5}  {:>15}  {:>8}  {:>15}  {:>12}",
        "f [Hz]", "law", "sim", "paper", "lag removed", "lag [deg]"
    );
    for (f, p_ilc, p_pid) in PAPER_MSE {
        let Some(r) = res.row(f) else {
            println!("{f:>6.1}  not in the sweep");
            continue;
        };
        for (law, mse, lr, lag, paper) in [
            (
                "ILC",
                &r.ilc_mse,
                &r.ilc_mse_lag_removed,
                &r.ilc_lag_deg,
                p_ilc,
            ),
            (
                "PID",
                &r.pid_mse,
                &r.pid_mse_lag_removed,
                &r.pid_lag_deg,
                p_pid,
            ),
        ] {
            println!(
                "{:>6.1} {:>5}  {:>15}  {:>8.1}  {:>15}  {:>12}",
                f,
                law,
                pm(mse, 1),
                paper,
                pm(lr, 1),
                pm(lag, 1)
            );
        }
    }
    let better = |f: f64| {
        res.row(f).map(|r| {
            if r.pid_mse.mean < r.ilc_mse.mean {
                "PID"
            } else {
                "ILC"
            }
        })
    };
    println!(
        "lower MSE: sim {} at 0.1 Hz, {} at 1.0 Hz; paper PID at 0.1 Hz, ILC at 1.0 Hz",
        better(0.1).unwrap_or("-"),
        better(1.0).unwrap_or("-")
    );
}

/// Model-based reading of the numbers; every figure quoted is from this sweep.
fn print_notes(res: &SweepResult) {
    let (Some(lo), Some(hi)) = (res.rows.first(), res.rows.last()) else {
        return;
    };
    let faster: Vec<String> = res
        .rows
        .iter()
        .filter(|r| r.ilc_speed.mean > r.pid_speed.mean)
        .map(|r| format!("{:.1}", r.frequency))
        .collect();
    println!("notes (sim vs paper)");
    let stride = |v: &Stats, f: f64| 100.0 * v.mean / f;
    println!(
        "- Speed: ILC faster at {} of {} frequencies{} (paper: all); ILC/PID {:.2} at {:.1} Hz, \
         {:.2} at {:.1} Hz. Both laws peak at the same A. The PID holds a clean sine at every \
         frequency, so its stride per cycle barely changes ({:.2} → {:.2} cm). The ILC only \
         equalises peaks: its bang-bang wave is a square at low f (A1 = {:.3} rad, above A, \
         but also A3 = {:.3} rad) and a lagged, rounded square at high f (A1 = {:.3}, \
         A3 = {:.3}); its stride falls from {:.2} to {:.2} cm. With Δβ = 2π/3 the odd \
         harmonics do not all drive the snake: the 3rd has phase delay 3Δβ = 2π (all modules \
         bend in unison, a standing C-bend: no thrust, only slip) and the 5th has 5Δβ ≡ −2π/3 \
         (a wave running tail to head: backward thrust), so the square's larger fundamental \
         buys little; and its steep switching transients excite the body's inertia, which \
         costs the ILC more as f rises (check with a sim params file with 10× gravity, where \
         friction dominates inertia). The paper's ILC advantage needs a PID that cannot hold \
         the sine, see below.",
        faster.len(),
        res.rows.len(),
        if faster.is_empty() {
            String::new()
        } else {
            format!(" ({} Hz)", faster.join(", "))
        },
        lo.ilc_speed.mean / lo.pid_speed.mean,
        lo.frequency,
        hi.ilc_speed.mean / hi.pid_speed.mean,
        hi.frequency,
        stride(&lo.pid_speed, lo.frequency),
        stride(&hi.pid_speed, hi.frequency),
        lo.ilc_fundamental.mean,
        lo.ilc_third.mean,
        hi.ilc_fundamental.mean,
        hi.ilc_third.mean,
        stride(&lo.ilc_speed, lo.frequency),
        stride(&hi.ilc_speed, hi.frequency),
    );
    println!(
        "- Why the sim's PID does not degrade with frequency as the paper's did: its plant is a \
         clean, linear, time-invariant second-order actuator with ≤ 10 ms valve delay and 0.3° \
         sensor noise, sampled at 60 Hz — still {:.0} samples per gait cycle at {:.1} Hz, with \
         the dominant pole (0.12 s) well inside the loop bandwidth, so a high integral gain \
         cancels most of the lag ({:.1}° at {:.1} Hz). The paper's robot likely adds what the \
         model leaves out: chamber hysteresis and creep, supply-pressure sag shared by the \
         modules, valve dead time and an I2C round trip per sample; these cap the usable gain, which is what makes a real PID fall \
         behind at 1 Hz. A weakly tuned PID (e.g. --pid-gains 2,2,0.02) gives the paper's \
         picture here: ILC faster at every frequency, PID lagging at 1 Hz.",
        60.0 / hi.frequency,
        hi.frequency,
        hi.pid_lag_deg.mean,
        hi.frequency
    );
    println!(
        "- MSE at {:.1} Hz: the actuator settles within a {:.0} s half-period, so the ILC's bend is \
         a square wave of amplitude A, for which A²(3/2 − 4/π) ≈ 0.23 A² = {:.0} deg² against \
         A·sin (measured {:.0}, the transitions are not instant; paper 108: the real module's \
         slower, softer response rounds the square). The PID tracks the slow sine to {:.1} deg² \
         (paper 32.9; the sim has no hysteresis and little noise): {} ordering as the paper.",
        lo.frequency,
        0.5 / lo.frequency,
        0.2268 * lo.ilc_amplitude.mean.to_degrees().powi(2),
        lo.ilc_mse.mean,
        lo.pid_mse.mean,
        if lo.pid_mse.mean < lo.ilc_mse.mean {
            "same"
        } else {
            "opposite"
        }
    );
    println!(
        "- MSE at {:.1} Hz: against the unshifted A·sin(ψ_i) the ILC's wave is {:.0}° late, the \
         actuator chain's phase lag, which the ILC cannot remove (it learns amplitudes, not \
         timing): {:.0} deg². With that lag removed its shape error is {:.1} deg², next to the \
         paper's 24.6 — the paper's figure is only reachable by comparing shapes. The PID: \
         {:.1} deg² ({:.1} lag removed) vs the paper's 83.5, for the reasons above: {} \
         ordering as the paper.",
        hi.frequency,
        hi.ilc_lag_deg.mean,
        hi.ilc_mse.mean,
        hi.ilc_mse_lag_removed.mean,
        hi.pid_mse.mean,
        hi.pid_mse_lag_removed.mean,
        if hi.ilc_mse.mean < hi.pid_mse.mean {
            "same"
        } else {
            "opposite"
        }
    );
}

fn write_outputs(a: &CmdArgs, cfg: &SweepConfig, res: &SweepResult) -> Result<()> {
    let mut csv = String::from(
        "frequency_hz,ilc_speed_mean_m_s,ilc_speed_sd_m_s,pid_speed_mean_m_s,pid_speed_sd_m_s,\
         ilc_mse_mean_deg2,ilc_mse_sd_deg2,pid_mse_mean_deg2,pid_mse_sd_deg2,\
         ilc_mse_lag_removed_deg2,pid_mse_lag_removed_deg2,ilc_lag_deg,pid_lag_deg,\
         ilc_amplitude_rad,pid_amplitude_rad,ilc_fundamental_rad,pid_fundamental_rad,\
         ilc_third_harmonic_rad,pid_third_harmonic_rad\n",
    );
    for r in &res.rows {
        let _ = writeln!(
            csv,
            "{},{:.6},{:.6},{:.6},{:.6},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.2},{:.2},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5}",
            r.frequency,
            r.ilc_speed.mean,
            r.ilc_speed.sd,
            r.pid_speed.mean,
            r.pid_speed.sd,
            r.ilc_mse.mean,
            r.ilc_mse.sd,
            r.pid_mse.mean,
            r.pid_mse.sd,
            r.ilc_mse_lag_removed.mean,
            r.pid_mse_lag_removed.mean,
            r.ilc_lag_deg.mean,
            r.pid_lag_deg.mean,
            r.ilc_amplitude.mean,
            r.pid_amplitude.mean,
            r.ilc_fundamental.mean,
            r.pid_fundamental.mean,
            r.ilc_third.mean,
            r.pid_third.mean
        );
    }
    let sweep_csv = a.out.join("sweep.csv");
    crate::outfile::write(&sweep_csv, csv)?;

    let mut runs = String::from(
        "law,frequency_hz,seed,speed_m_s,amplitude_rad,amp_mean_rad,amp_max_rel_err,mse_deg2,lag_deg,mse_lag_removed_deg2,fundamental_rad,third_harmonic_rad\n",
    );
    for r in &res.runs {
        let _ = writeln!(
            runs,
            "{},{},{},{:.6},{:.5},{:.5},{:.5},{:.3},{:.2},{:.3},{:.5},{:.5}",
            r.law.as_str(),
            r.frequency,
            r.seed,
            r.speed,
            r.amplitude,
            r.amp_mean,
            r.amp_max_rel_err,
            r.mse_deg2,
            r.lag_deg,
            r.mse_lag_removed_deg2,
            r.fundamental,
            r.third_harmonic
        );
    }
    let runs_csv = a.out.join("runs.csv");
    crate::outfile::write(&runs_csv, runs)?;

    let mut traces = String::from("law,frequency_hz,module,t_s,angle_deg,reference_deg\n");
    for r in res.runs.iter().filter(|r| r.trace.is_some()) {
        let Some(tr) = &r.trace else { continue };
        for k in 0..tr.t.len() {
            let _ = writeln!(
                traces,
                "{},{},{},{:.4},{:.3},{:.3}",
                r.law.as_str(),
                r.frequency,
                tr.module,
                tr.t[k],
                tr.angle[k].to_degrees(),
                tr.reference[k].to_degrees()
            );
        }
    }
    let traces_csv = a.out.join("traces.csv");
    crate::outfile::write(&traces_csv, traces)?;

    let mut panels = vec![speed_panel(res)];
    for &f in &cfg.trace_frequencies {
        panels.push(trace_panel(res, f, cfg.trace_module));
    }
    let svg = a.out.join("fig-a1.svg");
    write_svg(
        &svg,
        (600 * panels.len() as u32, 500),
        1,
        panels.len(),
        &panels,
    )?;
    println!(
        "\nwrote {}, {}, {}, {}",
        sweep_csv.display(),
        runs_csv.display(),
        traces_csv.display(),
        svg.display()
    );
    Ok(())
}

fn speed_panel(res: &SweepResult) -> Panel {
    let line = |g: fn(&srs_studies::sweep::SweepRow) -> Stats, k: f64| -> Vec<(f64, f64)> {
        res.rows
            .iter()
            .map(|r| {
                let s = g(r);
                (r.frequency, s.mean + k * s.sd)
            })
            .collect()
    };
    let mut series = Vec::new();
    for (name, rgb, g) in [
        (
            "ILC",
            ILC_RGB,
            (|r| r.ilc_speed) as fn(&srs_studies::sweep::SweepRow) -> Stats,
        ),
        ("PID", PID_RGB, |r| r.pid_speed),
    ] {
        series.push(Series::line(name, line(g, 0.0)).with_color(rgb));
        series.push(Series::dashed(format!("{name} ± sd"), line(g, 1.0)).with_color(rgb));
        series.push(Series::dashed("", line(g, -1.0)).with_color(rgb));
    }
    Panel {
        title: "A: speed vs gait frequency (mean ± sd over seeds)".into(),
        x_label: "gait frequency (Hz)".into(),
        y_label: "speed (m/s)".into(),
        series,
        ..Default::default()
    }
}

fn trace_panel(res: &SweepResult, f: f64, module: usize) -> Panel {
    let pts = |tr: &AngleTrace, v: &[f64]| -> Vec<(f64, f64)> {
        let t0 = tr.t.first().copied().unwrap_or(0.0);
        tr.t.iter()
            .zip(v)
            .map(|(t, a)| (t - t0, a.to_degrees()))
            .collect()
    };
    let (ilc, pid) = (res.trace(Law::Ilc, f), res.trace(Law::Pid, f));
    let mut series = Vec::new();
    // The reference first (black), so the responses draw over it.
    if let Some(tr) = ilc.or(pid) {
        series
            .push(Series::dashed("reference A·sin ψ", pts(tr, &tr.reference)).with_color(REF_RGB));
    }
    for (law, rgb, tr) in [(Law::Ilc, ILC_RGB, ilc), (Law::Pid, PID_RGB, pid)] {
        if let Some(tr) = tr {
            series.push(Series::line(law.as_str(), pts(tr, &tr.angle)).with_color(rgb));
        }
    }
    // With --pid-amplitude config the PID's reference differs from the ILC's.
    if let (Some(a), Some(b)) = (ilc, pid) {
        let differs = a
            .reference
            .iter()
            .zip(&b.reference)
            .any(|(x, y)| (x - y).abs() > 1e-6);
        if differs {
            series.push(Series::dashed("PID reference", pts(b, &b.reference)).with_color(PID_RGB));
        }
    }
    let mse = |law: Law| {
        res.runs
            .iter()
            .find(|r: &&RunResult| r.law == law && (r.frequency - f).abs() < 1e-9)
            .map_or(f64::NAN, |r| r.mse_deg2)
    };
    Panel {
        title: format!(
            "B: module {}, {f:.1} Hz (MSE ILC {:.1}, PID {:.1} deg²)",
            module + 1,
            mse(Law::Ilc),
            mse(Law::Pid)
        ),
        x_label: "t (s), last two periods, first seed; MSE over all modules".into(),
        y_label: "bending angle (deg)".into(),
        series,
        ..Default::default()
    }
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
    let mut head = format!("{:>6} {:>6} {:>6} {:>10}", "kp", "ki", "kd", "mean MSE");
    for f in &t.frequencies {
        let _ = write!(head, " {:>9}", format!("{f} Hz"));
    }
    for f in &t.frequencies {
        let _ = write!(head, " {:>9}", format!("v {f}"));
    }
    println!("{head}");
    let mut csv = String::from("kp,ki,kd,score_deg2");
    for f in &t.frequencies {
        let _ = write!(csv, ",mse_{f}hz_deg2");
    }
    for f in &t.frequencies {
        let _ = write!(csv, ",speed_{f}hz_m_s");
    }
    csv.push('\n');
    for (k, r) in rows.iter().enumerate() {
        let mut line = format!(
            "{:>6} {:>6} {:>6} {:>10.1}",
            r.gains.kp, r.gains.ki, r.gains.kd, r.score
        );
        let _ = write!(
            csv,
            "{},{},{},{:.3}",
            r.gains.kp, r.gains.ki, r.gains.kd, r.score
        );
        for m in &r.mse_deg2 {
            let _ = write!(line, " {m:>9.1}");
            let _ = write!(csv, ",{m:.3}");
        }
        for v in &r.speed {
            let _ = write!(line, " {v:>9.4}");
            let _ = write!(csv, ",{v:.6}");
        }
        csv.push('\n');
        if k < 15 {
            println!("{line}");
        }
    }
    let path = a.out.join("tune.csv");
    crate::outfile::write(&path, csv)?;
    println!("(best 15 of {total}; all in {})", path.display());
    Ok(())
}
