//! Issue 4 item 5, integration: the ILC on the simulator in-process (sim + sensing + controller),
//! and the Fig. A1 sweep machinery on a small sweep.

use srs_scenario::Scenario;
use srs_sim::SimParams;
use srs_studies::harness::Law;
use srs_studies::ilc_study::{IlcStudyConfig, run_study};
use srs_studies::sweep::{SweepConfig, load_controller_config, run_count, run_sweep};
use std::path::PathBuf;

fn repo(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path)
}

fn scenario() -> Scenario {
    Scenario::load(repo("deploy/scenarios/ilc-straight.toml")).expect("scenario")
}

#[test]
fn ilc_converges_and_straightens_the_gait() {
    let mut cfg = IlcStudyConfig::from_scenario(&scenario(), SimParams::default()).unwrap();
    // 1 Hz: learning starts after period 3, so 14 s give ~10 learning periods.
    cfg.duration = 14.0;
    let st = run_study(&cfg).unwrap();
    assert!(st.desired > 0.3, "desired amplitude {} rad", st.desired);

    let learning: Vec<_> = st
        .periods
        .iter()
        .filter(|p| p.stage == srs_control::ilc::IlcStage::Learning)
        .collect();
    assert!(learning.len() >= 8, "{} learning periods", learning.len());
    // The first learning periods start from bang-bang duties: some amplitudes are well above A.
    assert!(
        learning[0].max_rel_error > 0.05,
        "nothing to learn: {:.3}",
        learning[0].max_rel_error
    );
    // Issue 4 target: all eight within ±5 % by the 5th learning period; after that they stay
    // within a few % (sensor noise and the 60 Hz sampling of the peaks remain).
    let e5 = st.error_5th.expect("a 5th learning period");
    assert!(
        e5 <= 0.05,
        "5th learning period: max |A − A_d|/A_d = {e5:.3}"
    );
    for p in &learning[4..] {
        assert!(
            p.max_rel_error <= 0.06,
            "period {}: max |A − A_d|/A_d = {:.3}",
            p.period,
            p.max_rel_error
        );
    }
    // Duties stay in range and were actually moved off bang-bang.
    let last = learning.last().unwrap();
    assert!(
        last.duty_pos
            .iter()
            .chain(&last.duty_neg)
            .all(|d| (0.0..=1.0).contains(d))
    );
    assert!(
        last.duty_pos
            .iter()
            .chain(&last.duty_neg)
            .any(|d| *d < 0.95)
    );

    // Same seed, same window (after the 5th learning period): the heading drift per metre
    // falls by the 80 % against open loop.
    assert!(
        st.drift_open > 0.05,
        "open loop barely veers: {}",
        st.drift_open
    );
    assert!(
        st.drift_reduction() >= 0.8,
        "drift open {:.4} rad/m, ILC {:.4} rad/m",
        st.drift_open,
        st.drift_ilc
    );
}

#[test]
fn small_sweep_returns_finite_numbers() {
    let controller = load_controller_config(&repo("deploy/config/pid.toml")).unwrap();
    let mut cfg =
        SweepConfig::from_scenario(&scenario(), SimParams::default(), controller).unwrap();
    cfg.frequencies = vec![0.5, 1.0];
    cfg.trace_frequencies = vec![1.0];
    cfg.repeats = 1;
    // Shortest window the ILC allows (open loop, observation, 3 learning periods), to stay
    // quick in debug builds.
    cfg.settle_periods = 6;
    cfg.measure_periods = 2;
    let mut calls = Vec::new();
    let res = run_sweep(&cfg, |done, total, _| calls.push((done, total))).unwrap();
    assert_eq!(run_count(&cfg), 4);
    assert_eq!(calls, vec![(1, 4), (2, 4), (3, 4), (4, 4)]);
    assert_eq!(res.rows.len(), 2);
    assert_eq!(res.runs.len(), 4);
    for r in &res.runs {
        for (what, v) in [
            ("speed", r.speed),
            ("amplitude", r.amplitude),
            ("mse", r.mse_deg2),
            ("lag", r.lag_deg),
            ("mse lag removed", r.mse_lag_removed_deg2),
        ] {
            assert!(
                v.is_finite(),
                "{} {} Hz: {what} = {v}",
                r.law.as_str(),
                r.frequency
            );
        }
        assert!(r.mse_deg2 >= 0.0 && r.mse_lag_removed_deg2 >= 0.0);
        // Removing the best lag cannot make the fit worse (same reference, better phase).
        assert!(r.mse_lag_removed_deg2 <= r.mse_deg2 + 1e-6);
        if r.law == Law::Ilc {
            assert!(
                r.speed > 0.0,
                "ILC at {} Hz: speed {}",
                r.frequency,
                r.speed
            );
        }
    }
    for row in &res.rows {
        // One repeat: sd is 0 by definition, and the PID tracks the ILC's amplitude.
        assert_eq!(row.ilc_speed.n, 1);
        assert_eq!(row.ilc_speed.sd, 0.0);
        assert!((row.ilc_amplitude.mean - row.pid_amplitude.mean).abs() < 1e-6);
    }
    let tr = res.trace(Law::Pid, 1.0).expect("trace at 1.0 Hz");
    assert!(!tr.t.is_empty() && tr.t.len() == tr.angle.len() && tr.t.len() == tr.reference.len());
    assert!(res.trace(Law::Ilc, 0.5).is_none());
}
