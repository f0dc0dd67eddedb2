//! The studies' figures: `srs sim`'s path and angles (`sim.svg`), paper Fig. 4 (`fig4.svg`) and
//! appendix Fig. A1 (`fig-a1.svg`).

use crate::{Panel, Series, angles_panel};
use srs_studies::harness::Law;
use srs_studies::ilc_study::IlcStudy;
use srs_studies::open_loop::Sample;
use srs_studies::sweep::{AngleTrace, RunResult, Stats, SweepResult, SweepRow};

const ILC_RGB: (u8, u8, u8) = (31, 119, 180);
const PID_RGB: (u8, u8, u8) = (214, 39, 40);
const REF_RGB: (u8, u8, u8) = (0, 0, 0);

/// `sim.svg`: the centroid path, and the bending angles of `modules` modules.
pub fn sim(rows: &[Sample], modules: usize) -> [Panel; 2] {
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
    let angle_panel = angles_panel(modules, |i| {
        rows.iter().map(|(t, _, b)| (*t, b[i])).collect()
    });
    [path_panel, angle_panel]
}

/// `fig4.svg`: the bending angles of `n` modules under ILC up to `t_end`, and the centroid open
/// loop vs ILC.
pub fn fig4(st: &IlcStudy, n: usize, t_end: f64) -> [Panel; 2] {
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
    [angles, paths]
}

/// `fig-a1.svg`: speed against gait frequency, then the angle trace of `module` at each of
/// `trace_frequencies`.
pub fn fig_a1(res: &SweepResult, trace_frequencies: &[f64], module: usize) -> Vec<Panel> {
    let mut panels = vec![speed_panel(res)];
    for &f in trace_frequencies {
        panels.push(trace_panel(res, f, module));
    }
    panels
}

fn speed_panel(res: &SweepResult) -> Panel {
    let line = |g: fn(&SweepRow) -> Stats, k: f64| -> Vec<(f64, f64)> {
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
        ("ILC", ILC_RGB, (|r| r.ilc_speed) as fn(&SweepRow) -> Stats),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_svg_has_the_path_and_one_line_per_module() {
        let rows: Vec<Sample> = (0..20)
            .map(|k| (k as f64 * 0.1, Default::default(), Default::default()))
            .collect();
        let panels = sim(&rows, 4);
        let text = crate::svg((1400, 560), 1, 2, &panels).unwrap();
        for label in [
            "centroid path",
            "bending angles",
            "x (m)",
            "angle (rad)",
            "\ncentroid\n",
            "\nmodule 4\n",
        ] {
            assert!(text.contains(label), "{label}");
        }
        assert!(!text.contains("\nmodule 5\n"));
    }
}
