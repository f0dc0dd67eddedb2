//! Paper Fig. 4 on the simulator, as text: the per-period table, the CSV files and the
//! reproduction checks of `srs study ilc-straight`, pure functions of the study's result.

use crate::ilc_study::IlcStudy;
use std::fmt::Write as _;

/// The per-period table (as printed) and `periods.csv`, for `n` modules.
pub fn periods(st: &IlcStudy, n: usize) -> (String, String) {
    let mut table = String::new();
    let mut head = format!(
        "{:>6} {:>7} {:>10} {:>9}",
        "period", "t_end", "stage", "max err%"
    );
    for i in 0..n {
        let _ = write!(head, "  A+{i}    A-{i}  ");
    }
    let _ = writeln!(table, "{head}");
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
        let _ = writeln!(table, "{line}");
    }
    (table, csv)
}

/// `trace.csv`: the bending angles and centroid of the open-loop and the ILC run.
pub fn trace_csv(st: &IlcStudy, n: usize) -> String {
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
    trace
}

/// The reproduction checks as printed (target, measured, met), and the ones that failed.
pub fn checks(st: &IlcStudy) -> (String, Vec<String>) {
    let mut out = String::new();
    let amplitudes_ok = st.error_5th.is_some_and(|e| e <= 0.05);
    let drift_ok = st.drift_reduction() >= 0.8;
    let e5 = st
        .error_5th
        .map_or("n/a".into(), |e| format!("{:.1} %", e * 100.0));
    let within = st
        .first_within_5pct
        .map_or("never".into(), |k| format!("learning period {k}"));
    let _ = writeln!(out);
    let _ = writeln!(out, "{:<46} {:>14} {:>10}", "target", "measured", "met");
    let _ = writeln!(
        out,
        "{:<46} {:>14} {:>10}",
        "8 amplitudes within ±5 % by 5th learning period",
        e5,
        yes(amplitudes_ok)
    );
    let _ = writeln!(
        out,
        "{:<46} {:>14}",
        "first learning period within ±5 %", within
    );
    let _ = writeln!(
        out,
        "{:<46} {:>14}",
        format!(
            "heading drift open loop (rad/m, t ≥ {:.1} s)",
            st.drift_from
        ),
        format!("{:.4}", st.drift_open)
    );
    let _ = writeln!(
        out,
        "{:<46} {:>14}",
        "heading drift ILC (rad/m)",
        format!("{:.4}", st.drift_ilc)
    );
    let _ = writeln!(
        out,
        "{:<46} {:>14} {:>10}",
        "drift reduction (≥ 80 %)",
        format!("{:.1} %", st.drift_reduction() * 100.0),
        yes(drift_ok)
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
    (out, missed)
}

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "NO" }
}
