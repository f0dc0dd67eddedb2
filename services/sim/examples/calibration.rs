//! Prints the speed-vs-frequency table and the turning table (paper Table 3).
//!
//! `cargo run --release -p srs-sim --example calibration`

use srs_sim::trial::{run_trial, run_trial_with};
use srs_sim::{GaitParams, Sim, SimParams};
use std::f32::consts::{FRAC_PI_2, PI};

fn main() -> Result<(), srs_sim::SimError> {
    let ideal = SimParams::ideal();
    let dt = 1e-3;

    for (label, delay) in [("pi/2", FRAC_PI_2), ("2pi/3", 2.0 * PI / 3.0)] {
        println!("speed vs gait frequency, open loop u = 1, phase delay {label}, no variation");
        println!(
            "{:>7} {:>10} {:>12} {:>10} {:>10}",
            "f [Hz]", "v [m/s]", "stride [m]", "R [m]", "amp [rad]"
        );
        for f in [0.1f32, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.5] {
            let g = GaitParams::bang_bang(4, f, delay);
            let period = 1.0 / f64::from(f);
            let mut amp = 0.0f64;
            let r = run_trial_with(
                &ideal,
                1,
                g,
                (3.0 * period).max(8.0),
                (4.0 * period).max(8.0),
                dt,
                &mut |sim, _| {
                    if sim.time() > (3.0 * period).max(8.0) {
                        amp = amp.max(sim.bend_angles()[1].abs());
                    }
                },
            )?;
            println!(
                "{:>7.1} {:>10.4} {:>12.4} {:>10} {:>10.3}",
                f,
                r.speed_m_s,
                r.speed_m_s * period,
                radius(r.radius_m),
                amp
            );
        }
        println!();
    }

    println!("turning at 1.5 Hz, phase delay pi/2, open loop u = 1, no variation (paper Table 3)");
    println!(
        "{:>6} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "phi", "v [m/s]", "R [m]", "yaw[deg/s]", "left [m]", "right [m]"
    );
    for k in -3..=3 {
        let phi = 0.1 * k as f32;
        let mut g = GaitParams::bang_bang(4, 1.5, FRAC_PI_2);
        g.steering_offset = phi;
        let r = run_trial(&ideal, 1, g, 8.0, 8.0, dt)?;
        println!(
            "{:>6.1} {:>10.4} {:>10} {:>10.2} {:>10.3} {:>10.3}",
            phi,
            r.speed_m_s,
            radius(r.radius_m),
            r.heading_change_rad.to_degrees() / r.measured_s,
            r.left_m,
            r.right_m
        );
    }

    println!(
        "\nturning at 1.5 Hz with amplitude learning (Eq. 5, k = 0.3, paper §5.3 steering targets:"
    );
    println!(
        "large-bend side 0.7 rad, small side 0.7 -> 0.4 rad over |phi| 0 -> 0.3), no variation"
    );
    println!(
        "{:>6} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "phi", "v [m/s]", "R [m]", "left [m]", "right [m]", "u+ / u- [0]"
    );
    for k in -3..=3 {
        let phi = 0.1 * k as f32;
        let mut g = GaitParams::bang_bang(4, 1.5, FRAC_PI_2);
        g.steering_offset = phi;
        let mut learn = AmplitudeLearner::new(phi);
        let mut last = g;
        let r = run_trial_with(&ideal, 1, g, 12.0, 8.0, dt, &mut |sim, gait| {
            learn.step(sim, gait);
            last = *gait;
        })?;
        println!(
            "{:>6.1} {:>10.4} {:>10} {:>10.3} {:>10.3} {:>5.2} / {:<5.2}",
            phi,
            r.speed_m_s,
            radius(r.radius_m),
            r.left_m,
            r.right_m,
            last.duty_pos[0],
            last.duty_neg[0]
        );
    }

    println!("\nopen-loop straight gait with fabrication variation (1.5 Hz), seeds 1..=5");
    println!("{:>6} {:>10} {:>10}", "seed", "v [m/s]", "R [m]");
    for seed in 1..=5 {
        let g = GaitParams::bang_bang(4, 1.5, FRAC_PI_2);
        let r = run_trial(&SimParams::default(), seed, g, 8.0, 8.0, dt)?;
        println!(
            "{:>6} {:>10.4} {:>10}",
            seed,
            r.speed_m_s,
            radius(r.radius_m)
        );
    }

    println!("\nfriction quadrature: points per module vs straight speed and R(phi = 0.3), 1.5 Hz");
    println!("{:>6} {:>10} {:>10}", "points", "v [m/s]", "R [m]");
    for k in [1usize, 2, 3, 4, 8] {
        let mut q = ideal.clone();
        q.body.points_per_module = k;
        let straight = run_trial(
            &q,
            1,
            GaitParams::bang_bang(4, 1.5, FRAC_PI_2),
            8.0,
            8.0,
            dt,
        )?;
        let mut g = GaitParams::bang_bang(4, 1.5, FRAC_PI_2);
        g.steering_offset = 0.3;
        let turn = run_trial(&q, 1, g, 8.0, 8.0, dt)?;
        println!(
            "{:>6} {:>10.4} {:>10.3}",
            k, straight.speed_m_s, turn.radius_m
        );
    }

    println!("\nstep size: straight speed and R(phi = 0.3) at 1.5 Hz");
    println!("{:>8} {:>10} {:>10}", "dt [ms]", "v [m/s]", "R [m]");
    for h in [1e-3, 5e-4, 2.5e-4] {
        let straight = run_trial(
            &ideal,
            1,
            GaitParams::bang_bang(4, 1.5, FRAC_PI_2),
            8.0,
            8.0,
            h,
        )?;
        let mut g = GaitParams::bang_bang(4, 1.5, FRAC_PI_2);
        g.steering_offset = 0.3;
        let turn = run_trial(&ideal, 1, g, 8.0, 8.0, h)?;
        println!(
            "{:>8.2} {:>10.4} {:>10.3}",
            h * 1e3,
            straight.speed_m_s,
            turn.radius_m
        );
    }
    Ok(())
}

/// Minimal per-module amplitude learning (paper Eq. 5), a calibration aid
/// only: the ILC service owns the real one.
struct AmplitudeLearner {
    desired_pos: f64,
    desired_neg: f64,
    period: u64,
    max: [f64; 4],
    min: [f64; 4],
}

impl AmplitudeLearner {
    fn new(phi: f32) -> Self {
        let small = 0.7 - 0.3 * (f64::from(phi.abs()) / 0.3).min(1.0);
        let (desired_pos, desired_neg) = if phi >= 0.0 {
            (0.7, small)
        } else {
            (small, 0.7)
        };
        Self {
            desired_pos,
            desired_neg,
            period: 0,
            max: [0.0; 4],
            min: [0.0; 4],
        }
    }

    fn step(&mut self, sim: &Sim, gait: &mut GaitParams) {
        let period = sim.gait_output().period;
        if period != self.period {
            // Learn from period 2 on (open loop first, as in paper §4).
            if self.period >= 2 {
                for i in 0..4 {
                    let up = gait.duty_pos[i] + 0.3 * (self.desired_pos - self.max[i]) as f32;
                    let un = gait.duty_neg[i] + 0.3 * (self.desired_neg + self.min[i]) as f32;
                    gait.duty_pos[i] = up.clamp(0.0, 1.0);
                    gait.duty_neg[i] = un.clamp(0.0, 1.0);
                }
            }
            self.period = period;
            self.max = [f64::MIN; 4];
            self.min = [f64::MAX; 4];
        }
        let b = sim.bend_angles();
        for ((max, min), b) in self.max.iter_mut().zip(self.min.iter_mut()).zip(b) {
            *max = max.max(b);
            *min = min.min(b);
        }
    }
}

/// Radius for printing: "straight" beyond 1 km.
fn radius(r: f64) -> String {
    if r.abs() > 1000.0 {
        "straight".to_string()
    } else {
        format!("{r:.3}")
    }
}
