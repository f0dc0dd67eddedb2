//! Length of the shortest obstacle-free Dubins path (forward-only, curvature-bounded), closed form
//! (Shkel & Lumelsky 2001). It is the admissible heuristic of the A* planner and the lower bound
//! of the study; `tests::matches_dubins_paths_crate` cross-checks it against `dubins_paths`.

use std::f64::consts::TAU;

use crate::geometry::Pose;

fn m2pi(a: f64) -> f64 {
    crate::geometry::mod_tau(a)
}

/// Shortest Dubins path length from `a` to `b` with minimum turning radius `rho`.
pub fn dubins_length(a: Pose, b: Pose, rho: f64) -> f64 {
    dubins_length_sc(a, a.theta.sin_cos(), b, b.theta.sin_cos(), rho)
}

/// [`dubins_length`] with the (sin, cos) of both headings already known (the search rotates the
/// parent's by the primitive's, saving the trigonometry per child).
pub fn dubins_length_sc(a: Pose, sca: (f64, f64), b: Pose, scb: (f64, f64), rho: f64) -> f64 {
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let big_d = (dx * dx + dy * dy).sqrt();
    let d = big_d / rho;
    let (th, sth, cth) = if big_d > 0.0 {
        (dy.atan2(dx), dy / big_d, dx / big_d)
    } else {
        (0.0, 0.0, 1.0)
    };
    let al = m2pi(a.theta - th);
    let be = m2pi(b.theta - th);
    // sin/cos of (heading - th) by the angle-difference identities.
    let sa = sca.0 * cth - sca.1 * sth;
    let ca = sca.1 * cth + sca.0 * sth;
    let sb = scb.0 * cth - scb.1 * sth;
    let cb = scb.1 * cth + scb.0 * sth;
    let cab = ca * cb + sa * sb;
    let mut best = f64::INFINITY;

    // The LSL and LRL words share one angle, RSR and RLR another.
    let t_l = (cb - ca).atan2(d + sa - sb);
    let t_r = (ca - cb).atan2(d - sa + sb);
    // LSL
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
    if p2 >= 0.0 {
        let tmp = t_l;
        best = best.min(m2pi(tmp - al) + p2.sqrt() + m2pi(be - tmp));
    }
    // RSR
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
    if p2 >= 0.0 {
        let tmp = t_r;
        best = best.min(m2pi(al - tmp) + p2.sqrt() + m2pi(tmp - be));
    }
    // LSR
    let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
        best = best.min(m2pi(tmp - al) + p + m2pi(tmp - be));
    }
    // RSL
    let p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
        best = best.min(m2pi(al - tmp) + p + m2pi(be - tmp));
    }
    // RLR
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = m2pi(TAU - tmp.acos());
        let t = m2pi(al - t_r + p / 2.0);
        best = best.min(t + p + m2pi(al - be - t + p));
    }
    // LRL
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = m2pi(TAU - tmp.acos());
        // atan2(ca - cb, d + sa - sb) = -t_l
        let t = m2pi(-al + t_l + p / 2.0);
        best = best.min(t + p + m2pi(be - al - t + p));
    }
    best * rho
}

#[cfg(test)]
mod tests {
    use super::*;
    use dubins_paths::f64::{DubinsPath, PosRot};
    use proptest::prelude::*;

    fn crate_len(a: Pose, b: Pose, rho: f64) -> f64 {
        DubinsPath::shortest_from(
            PosRot::from_floats(a.x, a.y, a.theta),
            PosRot::from_floats(b.x, b.y, b.theta),
            rho,
        )
        .map(|p| p.length())
        .unwrap_or(f64::INFINITY)
    }

    #[test]
    fn straight_and_u_turn() {
        let a = Pose::new(0.0, 0.0, 0.0);
        assert!((dubins_length(a, Pose::new(2.0, 0.0, 0.0), 0.5) - 2.0).abs() < 1e-9);
        // A U-turn onto the parallel line 2 rho to the left is a half circle.
        let u = dubins_length(a, Pose::new(0.0, 1.0, std::f64::consts::PI), 0.5);
        assert!((u - std::f64::consts::PI * 0.5).abs() < 1e-9, "{u}");
    }

    proptest! {
        #[test]
        fn matches_dubins_paths_crate(
            x in -3.0..3.0f64, y in -3.0..3.0f64, t0 in -4.0..4.0f64, t1 in -4.0..4.0f64,
            rho in 0.05..1.5f64,
        ) {
            let a = Pose::new(0.1, -0.2, t0);
            let b = Pose::new(x, y, t1);
            let ours = dubins_length(a, b, rho);
            let theirs = crate_len(a, b, rho);
            prop_assert!((ours - theirs).abs() < 1e-6 * (1.0 + theirs), "{} vs {}", ours, theirs);
        }

        #[test]
        fn never_shorter_than_euclid(
            x in -3.0..3.0f64, y in -3.0..3.0f64, t0 in -4.0..4.0f64, t1 in -4.0..4.0f64,
        ) {
            let a = Pose::new(0.0, 0.0, t0);
            let b = Pose::new(x, y, t1);
            prop_assert!(dubins_length(a, b, 0.3) >= a.distance(&b) - 1e-9);
        }
    }
}
