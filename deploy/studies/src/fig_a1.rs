//! Paper appendix Fig. A1 on the simulator, as text: the tables, the notes that read them and
//! the CSV files of `srs study ilc-vs-pid` (and of its `--tune` grid search), pure functions of
//! the sweep's result.

use crate::sweep::{PidAmplitude, Stats, SweepConfig, SweepResult, TuneConfig, TuneRow};
use std::fmt::Write as _;

/// Paper Fig. A1B, mean squared error against the sinusoid, deg²: (f, ILC, PID).
pub const PAPER_MSE: [(f64, f64, f64); 2] = [(0.1, 108.13, 32.90), (1.0, 24.64, 83.52)];

/// The lines `srs study ilc-vs-pid` opens with: the scenario and sweep, the PID's gains (from
/// `pid_config`) and amplitude, the measuring window.
pub fn header(scenario: &str, pid_config: &str, cfg: &SweepConfig) -> String {
    let mut out = String::new();
    let gains: Vec<String> = cfg
        .controller
        .pid
        .gains
        .iter()
        .map(|g| format!("kp {} ki {} kd {}", g.kp, g.ki, g.kd))
        .collect();
    let _ = writeln!(
        out,
        "ILC vs PID (paper Fig. A1): scenario {}, {} frequencies, phase delay {:.3} rad, {} seeds ({}..), ILC k = {}",
        scenario,
        cfg.frequencies.len(),
        cfg.phase_delay,
        cfg.repeats,
        cfg.base_seed,
        cfg.controller.ilc.gain
    );
    let _ = writeln!(
        out,
        "PID gains ({}): {}; amplitude: {}",
        pid_config,
        gains.join(" | "),
        match cfg.pid_amplitude {
            PidAmplitude::MatchIlc => "the ILC's for the same snake and frequency".to_string(),
            PidAmplitude::Config => format!("{} rad", cfg.controller.pid.amplitude),
        }
    );
    let _ = writeln!(
        out,
        "window: skip {} periods, measure {} whole periods (speed: centroid path sampled once per period)",
        cfg.settle_periods, cfg.measure_periods
    );
    out
}

fn pm(s: &Stats, prec: usize) -> String {
    format!("{:.prec$} ± {:.prec$}", s.mean, s.sd)
}

pub fn speed_table(res: &SweepResult) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "speed vs gait frequency (m/s, mean ± sd over the seeds)"
    );
    let _ = writeln!(
        out,
        "{:>6}  {:>17}  {:>17}  {:>7}  {:>7}  {:>13}  {:>13}",
        "f [Hz]", "ILC", "PID", "ILC/PID", "A [rad]", "A1 ILC / PID", "A3 ILC / PID"
    );
    for r in &res.rows {
        let _ = writeln!(
            out,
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
    let _ = writeln!(
        out,
        "A: reference amplitude (the ILC's desired one; the PID tracks it unless --pid-amplitude \
         config); A1, A3: amplitude of the bend's 1st and 3rd harmonic, rad"
    );
    out
}

pub fn mse_table(res: &SweepResult) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "bending-angle MSE against A·sin(ψ_i), deg², mean ± sd over seeds (all modules)"
    );
    let _ = writeln!(
        out,
        "{:>6} {:>5}  {:>15}  {:>8}  {:>15}  {:>12}",
        "f [Hz]", "law", "sim", "paper", "lag removed", "lag [deg]"
    );
    for (f, p_ilc, p_pid) in PAPER_MSE {
        let Some(r) = res.row(f) else {
            let _ = writeln!(out, "{f:>6.1}  not in the sweep");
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
            let _ = writeln!(
                out,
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
    let _ = writeln!(
        out,
        "lower MSE: sim {} at 0.1 Hz, {} at 1.0 Hz; paper PID at 0.1 Hz, ILC at 1.0 Hz",
        better(0.1).unwrap_or("-"),
        better(1.0).unwrap_or("-")
    );
    out
}

/// Model-based reading of the numbers; every figure quoted is from this sweep.
pub fn notes(res: &SweepResult) -> String {
    let mut out = String::new();
    let (Some(lo), Some(hi)) = (res.rows.first(), res.rows.last()) else {
        return out;
    };
    let faster: Vec<String> = res
        .rows
        .iter()
        .filter(|r| r.ilc_speed.mean > r.pid_speed.mean)
        .map(|r| format!("{:.1}", r.frequency))
        .collect();
    let _ = writeln!(out, "notes (sim vs paper)");
    let stride = |v: &Stats, f: f64| 100.0 * v.mean / f;
    let _ = writeln!(
        out,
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
    let _ = writeln!(
        out,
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
    let _ = writeln!(
        out,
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
    let _ = writeln!(
        out,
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
    out
}

/// `sweep.csv`: one row per frequency, mean and sd over the seeds.
pub fn sweep_csv(res: &SweepResult) -> String {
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
    csv
}

/// `runs.csv`: one row per run (law, frequency, seed).
pub fn runs_csv(res: &SweepResult) -> String {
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
    runs
}

/// `traces.csv`: the bending-angle traces kept for the plots.
pub fn traces_csv(res: &SweepResult) -> String {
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
    traces
}

/// The grid search's table (the best 15 rows, as printed) and `tune.csv` (every row).
pub fn tune_report(t: &TuneConfig, rows: &[TuneRow]) -> (String, String) {
    let mut table = String::new();
    let mut head = format!("{:>6} {:>6} {:>6} {:>10}", "kp", "ki", "kd", "mean MSE");
    for f in &t.frequencies {
        let _ = write!(head, " {:>9}", format!("{f} Hz"));
    }
    for f in &t.frequencies {
        let _ = write!(head, " {:>9}", format!("v {f}"));
    }
    let _ = writeln!(table, "{head}");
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
            let _ = writeln!(table, "{line}");
        }
    }
    (table, csv)
}
