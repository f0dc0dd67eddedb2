//! Physics and behaviour checks of the simulator (docs/algorithms.md#eq-2-4-dynamics).
//!
//! Short runs at the largest allowed step (1 ms) so the debug build stays fast.

use srs_sim::trial::run_trial;
use srs_sim::{GaitParams, Pose, Sim, SimError, SimParams};
use std::f32::consts::FRAC_PI_2;

const DT: f64 = 1e-3;

fn ideal() -> SimParams {
    SimParams::ideal()
}

fn gait(f: f32, phi: f32) -> GaitParams {
    let mut g = GaitParams::bang_bang(4, f, FRAC_PI_2);
    g.steering_offset = phi;
    g
}

/// Runs with the command refreshed every 50 ms.
fn drive(sim: &mut Sim, g: GaitParams, duration: f64) {
    let steps = (duration / DT).round() as u64;
    for k in 0..steps {
        if k % 50 == 0 {
            sim.set_command(g, sim.time()).unwrap();
        }
        sim.step(DT).unwrap();
    }
}

#[test]
fn isotropic_friction_does_not_progress() {
    let mut p = ideal();
    p.friction.mu_t = 0.4;
    p.friction.mu_n = 0.4;
    let r = run_trial(&p, 1, gait(1.0, 0.0), 2.0, 4.0, DT).unwrap();
    eprintln!(
        "isotropic: speed {:.2e} m/s, heading change {:.2e} rad",
        r.speed_m_s, r.heading_change_rad
    );
    assert!(r.speed_m_s <= 1e-3, "isotropic speed {} m/s", r.speed_m_s);
    // The anisotropic snake, same gait, does progress.
    let a = run_trial(&ideal(), 1, gait(1.0, 0.0), 2.0, 4.0, DT).unwrap();
    assert!(a.speed_m_s > 0.05, "anisotropic speed {} m/s", a.speed_m_s);
}

#[test]
fn moves_head_first() {
    let r = run_trial(&ideal(), 1, gait(1.0, 0.0), 2.0, 3.0, DT).unwrap();
    assert!(r.forward_m > 0.1, "forward {} m", r.forward_m);
}

#[test]
fn speed_rises_with_frequency() {
    let mut last = 0.0;
    for f in [0.1f32, 0.4, 0.7, 1.0] {
        let period = 1.0 / f64::from(f);
        let r = run_trial(&ideal(), 1, gait(f, 0.0), 1.0 * period, period, DT).unwrap();
        assert!(
            r.speed_m_s > last * 1.2,
            "f={f}: {} after {last}",
            r.speed_m_s
        );
        last = r.speed_m_s;
    }
}

#[test]
fn steering_offset_sign() {
    // Positive φ turns counter-clockwise (θ increases), negative clockwise.
    let left = run_trial(&ideal(), 1, gait(1.5, 0.2), 2.0, 4.0, DT).unwrap();
    let right = run_trial(&ideal(), 1, gait(1.5, -0.2), 2.0, 4.0, DT).unwrap();
    assert!(left.heading_change_rad > 0.2, "{left:?}");
    assert!(right.heading_change_rad < -0.2, "{right:?}");
    assert!(left.radius_m > 0.0 && right.radius_m < 0.0);
    // Mirror symmetry of the ideal snake.
    let asym = (left.radius_m + right.radius_m).abs() / left.radius_m;
    assert!(
        asym < 0.15,
        "left {} m, right {} m",
        left.radius_m,
        right.radius_m
    );
}

#[test]
fn calibration_near_table3() {
    // Paper Table 3 at 1.5 Hz: 0.11-0.17 m/s; radius 0.67-0.79 m at |φ| = 0.3.
    let straight = run_trial(&ideal(), 1, gait(1.5, 0.0), 2.0, 4.0, DT).unwrap();
    assert!((0.11..=0.17).contains(&straight.speed_m_s), "{straight:?}");
    assert!(straight.radius_m.abs() > 20.0, "{straight:?}");
    let turn = run_trial(&ideal(), 1, gait(1.5, 0.3), 2.0, 4.0, DT).unwrap();
    assert!((0.6..=0.9).contains(&turn.radius_m), "{turn:?}");
    assert!((0.09..=0.17).contains(&turn.speed_m_s), "{turn:?}");
}

#[test]
fn variations_make_open_loop_veer() {
    let p = SimParams::default().with_variation(0.15, 0.15);
    let ideal_run = run_trial(&ideal(), 4, gait(1.0, 0.0), 2.0, 4.0, DT).unwrap();
    let varied = run_trial(&p, 4, gait(1.0, 0.0), 2.0, 4.0, DT).unwrap();
    assert!(ideal_run.heading_change_rad.abs() < 0.01, "{ideal_run:?}");
    assert!(varied.heading_change_rad.abs() > 0.1, "{varied:?}");
    assert!(varied.radius_m.abs() < 20.0, "{varied:?}");
}

#[test]
fn no_motion_without_actuation() {
    let mut sim = Sim::new(SimParams::default(), 3).unwrap();
    for _ in 0..2000 {
        sim.step(DT).unwrap();
    }
    let p = sim.pose();
    assert_eq!((p.x, p.y, p.theta), (0.0, 0.0, 0.0));
    assert!(sim.bend_angles().iter().all(|&b| b == 0.0));
    assert!(sim.deadman_tripped());
}

#[test]
fn comes_to_rest_after_deadman() {
    // Energy is not created: once the chambers vent and the body straightens,
    // friction brings everything to rest and it stays there.
    let mut sim = Sim::new(SimParams::default(), 5).unwrap();
    drive(&mut sim, gait(1.0, 0.0), 2.0);
    for _ in 0..3000 {
        sim.step(DT).unwrap();
    }
    assert!(sim.deadman_tripped());
    assert!(
        sim.pressures_kpa()[..4]
            .iter()
            .all(|&(a, b)| a < 1e-6 && b < 1e-6)
    );
    let before = sim.pose();
    for _ in 0..500 {
        sim.step(DT).unwrap();
    }
    let after = sim.pose();
    let (v, w) = sim.velocity();
    assert!(v.x.hypot(v.y) < 1e-6 && w.abs() < 1e-5, "{v:?} {w}");
    assert!((after.x - before.x).hypot(after.y - before.y) < 1e-6);
}

#[test]
fn deadman_vents_after_250ms() {
    let mut sim = Sim::new(SimParams::default(), 6).unwrap();
    sim.set_command(gait(1.0, 0.0), 0.0).unwrap();
    for _ in 0..240 {
        sim.step(DT).unwrap();
    }
    assert!(!sim.deadman_tripped());
    assert!(
        sim.gait_output()
            .drives()
            .iter()
            .any(|d| d.valves.a || d.valves.b)
    );
    for _ in 0..20 {
        sim.step(DT).unwrap();
    }
    assert!(sim.deadman_tripped());
    assert!(
        sim.gait_output()
            .drives()
            .iter()
            .all(|d| !d.valves.a && !d.valves.b)
    );
    // An invalid command does not re-arm it.
    let mut bad = gait(1.0, 0.0);
    bad.duty_pos[0] = f32::NAN;
    assert!(matches!(
        sim.set_command(bad, sim.time()),
        Err(SimError::Gait(_))
    ));
    let wrong = GaitParams::bang_bang(3, 1.0, FRAC_PI_2);
    assert!(matches!(
        sim.set_command(wrong, sim.time()),
        Err(SimError::ModuleMismatch { got: 3, have: 4 })
    ));
    assert!(sim.set_command(gait(1.0, 0.0), f64::NAN).is_err());
    sim.step(DT).unwrap();
    assert!(sim.deadman_tripped());
    // A valid one does.
    sim.set_command(gait(1.0, 0.0), sim.time()).unwrap();
    sim.step(DT).unwrap();
    assert!(!sim.deadman_tripped());
}

#[test]
fn supply_ramp_grows_amplitude() {
    // Flow rises over seconds after start-up (paper Fig. 4A): the first
    // period's amplitude is below a later one's.
    let mut sim = Sim::new(ideal(), 7).unwrap();
    let amp = |sim: &mut Sim| {
        let mut a = 0.0f64;
        let g = gait(1.0, 0.0);
        for k in 0..1000 {
            if k % 50 == 0 {
                sim.set_command(g, sim.time()).unwrap();
            }
            sim.step(DT).unwrap();
            a = a.max(sim.bend_angles()[0].abs());
        }
        a
    };
    let first = amp(&mut sim);
    for _ in 0..3 {
        amp(&mut sim);
    }
    let later = amp(&mut sim);
    assert!(first < later - 0.02, "first {first}, later {later}");
    // Full-pressure bend 0.81 rad; at 1 Hz the steady amplitude gets close.
    assert!((0.7..=0.81).contains(&later), "{later}");
}

#[test]
fn deterministic_per_seed() {
    let run = |seed| {
        let mut sim = Sim::new(SimParams::default(), seed).unwrap();
        drive(&mut sim, gait(1.0, 0.1), 1.0);
        (sim.pose(), sim.sample_sensors(), sim.mocap_frame())
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11).0, run(12).0);
    let a = Sim::new(SimParams::default(), 1).unwrap();
    let b = Sim::new(SimParams::default(), 2).unwrap();
    assert_ne!(a.variation(0), b.variation(0));
    assert!(a.variation(4).is_none());
    let (va, vb) = a.variation(0).unwrap();
    for v in [va, vb] {
        assert!((0.85..=1.15).contains(&v.gain) && (0.85..=1.15).contains(&v.flow));
    }
}

#[test]
fn sensors_invert_to_bend_angles() {
    let mut sim = Sim::new(SimParams::default(), 8).unwrap();
    drive(&mut sim, gait(1.0, 0.0), 1.3);
    let truth = sim.bend_angles();
    let s = sim.sample_sensors();
    let cal = *sim.calibration();
    assert_eq!(s.modules, 4);
    for (raw, truth) in s.raw.iter().zip(truth.iter()).take(4) {
        let angle = cal.angle_from_counts(f64::from(*raw));
        // 5 mrad noise (1σ) plus quantisation.
        assert!((angle - truth).abs() < 0.03, "{angle} vs {truth}");
    }
    let f = sim.mocap_frame();
    let exact = sim.markers();
    assert_eq!(f.count, 8);
    for (a, b) in f.points.iter().zip(exact.points.iter()).take(8) {
        assert!((a.x - b.x).hypot(a.y - b.y) < 0.005);
    }
    // Marker spacing: module chord <= arc.
    for i in 0..4 {
        let d = (exact.points[2 * i].x - exact.points[2 * i + 1].x)
            .hypot(exact.points[2 * i].y - exact.points[2 * i + 1].y);
        assert!(d <= 0.1 + 1e-12 && d > 0.09, "{d}");
    }
}

#[test]
fn pose_and_step_errors() {
    let mut sim = Sim::new(SimParams::default(), 9).unwrap();
    sim.set_pose(Pose {
        x: 1.0,
        y: 2.0,
        theta: 0.5,
    })
    .unwrap();
    assert_eq!(sim.pose().x, 1.0);
    assert!(
        sim.set_pose(Pose {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0
        })
        .is_err()
    );
    assert!(matches!(sim.step(0.0011), Err(SimError::Step(_))));
    assert!(sim.advance(0.0105, DT).is_ok());
    assert!((sim.time() - 0.0105).abs() < 1e-12);
    let mut p = SimParams::default();
    p.body.rigid_mass_kg = -1.0;
    assert!(matches!(Sim::new(p, 0), Err(SimError::Param { .. })));
}

#[test]
fn several_snakes_are_independent() {
    let mut a = Sim::new(ideal(), 1).unwrap();
    let mut b = Sim::new(ideal(), 1).unwrap();
    let mut c = Sim::new(ideal(), 1).unwrap();
    drive(&mut a, gait(1.0, 0.2), 1.0);
    drive(&mut b, gait(1.0, 0.2), 1.0);
    drive(&mut c, gait(1.0, -0.2), 1.0);
    assert_eq!(a.pose(), b.pose());
    assert_ne!(a.pose(), c.pose());
}

#[test]
fn step_size_converged() {
    // Implicit friction: halving the step changes speed and turn rate by < 2 %.
    let coarse = run_trial(&ideal(), 1, gait(1.5, 0.3), 2.0, 2.0, 1e-3).unwrap();
    let fine = run_trial(&ideal(), 1, gait(1.5, 0.3), 2.0, 2.0, 5e-4).unwrap();
    let dv = (coarse.speed_m_s - fine.speed_m_s).abs() / fine.speed_m_s;
    let dh = (coarse.heading_change_rad - fine.heading_change_rad).abs() / fine.heading_change_rad;
    assert!(dv < 0.02 && dh < 0.02, "{coarse:?} vs {fine:?}");
}

#[test]
fn duty_sets_amplitude() {
    // The ILC's lever (Eq. 5): lower duty, lower bending amplitude; u = 0.5
    // balances the chambers. Measured after the supply has ramped up.
    let amplitude = |u: f32| {
        let mut sim = Sim::new(ideal(), 1).unwrap();
        let mut g = gait(1.0, 0.0);
        g.duty_pos = [u; 8];
        g.duty_neg = [u; 8];
        drive(&mut sim, g, 6.0);
        let mut a = 0.0f64;
        for k in 0..1000 {
            if k % 50 == 0 {
                sim.set_command(g, sim.time()).unwrap();
            }
            sim.step(DT).unwrap();
            a = a.max(sim.bend_angles()[1].abs());
        }
        a
    };
    let full = amplitude(1.0);
    let mid = amplitude(0.85);
    let low = amplitude(0.7);
    let zero = amplitude(0.5);
    eprintln!("amplitude at u = 1, 0.85, 0.7, 0.5: {full:.3} {mid:.3} {low:.3} {zero:.3}");
    assert!(
        full > 0.75 && full > mid + 0.05 && mid > low + 0.05,
        "{full} {mid} {low}"
    );
    // Roughly linear in (2u − 1): the chambers' mean pressures subtract.
    let linear = |u: f64| full * (2.0 * u - 1.0);
    assert!((mid - linear(0.85)).abs() < 0.08 && (low - linear(0.7)).abs() < 0.08);
    assert!(zero < 0.05, "{zero}");
}

mod robustness {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// Any valid command and step keeps the state finite; bad input is an error, not a panic.
        #[test]
        fn state_stays_finite(
            f in 0.0f32..5.0, db in -3.0f32..3.0, phi in -1.0f32..=1.0,
            up in 0.0f32..=1.0, un in 0.0f32..=1.0, dt in 1e-5f64..=1e-3,
            seed in 0u64..1000, raw_dt in proptest::num::f64::ANY,
        ) {
            let mut sim = Sim::new(SimParams::default(), seed).unwrap();
            let mut g = GaitParams::bang_bang(4, f, db);
            g.steering_offset = phi;
            g.duty_pos = [up; 8];
            g.duty_neg = [un; 8];
            for k in 0..300 {
                if k % 40 == 0 {
                    sim.set_command(g, sim.time()).unwrap();
                }
                sim.step(dt).unwrap();
            }
            let p = sim.pose();
            prop_assert!(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite());
            prop_assert!(sim.bend_angles().iter().all(|b| b.is_finite() && b.abs() < 1.5));
            let _ = sim.step(raw_dt);
            let _ = sim.advance(1e-3, raw_dt);
            prop_assert!(sim.pose().x.is_finite());
        }
    }
}
