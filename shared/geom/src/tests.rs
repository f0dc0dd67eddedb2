use super::*;
use proptest::prelude::*;

/// The reference: the `fmod` form every caller used before (srs-msgs' wrap).
fn wrap_fmod(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let mut w = a % TAU;
    if w <= -PI {
        w += TAU;
    } else if w > PI {
        w -= TAU;
    }
    w
}

#[test]
fn wrap_edges() {
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert_eq!(wrap_angle(TAU), 0.0);
    assert_eq!(wrap_angle(3.0 * PI), PI);
    assert_eq!(wrap_angle(0.0), 0.0);
    assert!(wrap_angle(f64::NAN).is_nan());
    assert_eq!(wrap_angle(f64::INFINITY), f64::INFINITY);
    for a in [-10.0, -3.2, -PI, -1.0, 0.0, 1.0, 3.0, 3.2, 10.0] {
        let w = wrap_angle(a);
        assert!(w > -PI && w <= PI, "{a} -> {w}");
    }
}

#[test]
fn solve3_solves_and_rejects_singular() {
    let a = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
    let x = Vector3::new(1.0, -2.0, 0.5);
    let got = solve3(a, a * x).unwrap();
    assert!((got - x).norm() < 1e-12, "{got}");
    let singular = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 1.0);
    assert!(solve3(singular, Vector3::new(1.0, 2.0, 3.0)).is_none());
    assert!(solve3(Matrix3::zeros(), Vector3::zeros()).is_none());
}

#[test]
fn circle_fit_needs_three_points() {
    let pts = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0)];
    assert!(fit_circle(&pts).is_none());
    assert!(fit_circle(&[]).is_none());
}

#[test]
fn pose_helpers() {
    let p = Pose2::new(1.0, 2.0, 0.5);
    assert_eq!(p.reversed(), Pose2::new(1.0, 2.0, 0.5 + PI - TAU));
    assert_eq!(p.distance(&Pose2::new(4.0, 6.0, 0.0)), 5.0);
    assert_eq!(p.position(), Point2::new(1.0, 2.0));
    let h = p.heading_vector();
    assert!((h.x - 0.5f64.cos()).abs() < 1e-15 && (h.y - 0.5f64.sin()).abs() < 1e-15);
    // The isometry maps the body frame's x axis onto the heading.
    let ahead = p.to_isometry() * Point2::new(1.0, 0.0);
    assert!((ahead - (p.position() + h)).norm() < 1e-15);
}

proptest! {
    #[test]
    fn wrap_lands_in_range(a in -1.0e6f64..1.0e6) {
        let w = wrap_angle(a);
        prop_assert!(w > -PI && w <= PI, "{a} -> {w}");
    }

    #[test]
    fn wrap_is_idempotent(a in -1.0e6f64..1.0e6) {
        let w = wrap_angle(a);
        prop_assert_eq!(wrap_angle(w), w);
    }

    #[test]
    fn wrap_is_congruent_mod_tau(a in -1.0e6f64..1.0e6) {
        let w = wrap_angle(a);
        let k = ((a - w) / TAU).round();
        // fmod is exact, so the error is the rounding of k * TAU.
        prop_assert!((a - w - k * TAU).abs() <= 1e-15 * a.abs().max(1.0), "{a} -> {w}");
    }

    #[test]
    fn wrap_is_bit_identical_to_fmod_form(a in -1.0e6f64..1.0e6) {
        prop_assert_eq!(wrap_angle(a).to_bits(), wrap_fmod(a).to_bits());
    }

    #[test]
    fn wrap_keeps_in_range_angles(a in -PI..=PI) {
        prop_assume!(a > -PI);
        prop_assert_eq!(wrap_angle(a).to_bits(), a.to_bits());
    }

    #[test]
    fn pose_isometry_round_trip(x in -100.0f64..100.0, y in -100.0f64..100.0, t in -PI..=PI) {
        prop_assume!(t > -PI);
        let p = Pose2::new(x, y, t);
        let iso: Isometry2 = p.into();
        let q = Pose2::from(iso);
        prop_assert_eq!((q.x, q.y), (x, y));
        prop_assert!(wrap_angle(q.theta - t).abs() < 1e-12, "{t} -> {}", q.theta);
        prop_assert!(q.theta > -PI && q.theta <= PI);
        // and back again: the isometry is unchanged
        let iso2 = q.to_isometry();
        prop_assert!((iso2.rotation.angle_to(&iso.rotation)).abs() < 1e-12);
    }

    #[test]
    fn reversed_twice_is_the_pose(x in -10.0f64..10.0, t in -PI..=PI) {
        prop_assume!(t > -PI);
        let p = Pose2::new(x, -x, t);
        let q = p.reversed().reversed();
        prop_assert!(wrap_angle(q.theta - t).abs() < 1e-12);
        prop_assert!(headings_differ_by_pi(p.theta, p.reversed().theta));
    }

    #[test]
    fn circle_fit_recovers_a_circle(
        cx in -10.0f64..10.0, cy in -10.0f64..10.0, r in 0.05f64..20.0,
        a0 in -PI..PI, span in 0.5f64..TAU, n in 3usize..60,
    ) {
        let pts: Vec<Point2> = (0..n)
            .map(|k| {
                let a = a0 + span * k as f64 / n as f64;
                Point2::new(cx + r * a.cos(), cy + r * a.sin())
            })
            .collect();
        let c = fit_circle(&pts).expect("a circle");
        let tol = 1e-6 * (1.0 + r + cx.abs() + cy.abs());
        prop_assert!((c.center.x - cx).abs() < tol && (c.center.y - cy).abs() < tol, "{c:?}");
        prop_assert!((c.radius - r).abs() < tol, "{c:?}");
    }

    #[test]
    fn circle_fit_rejects_collinear_points(
        x0 in -100.0f64..100.0, y0 in -100.0f64..100.0, dir in -PI..PI,
        ts in proptest::collection::vec(-50.0f64..50.0, 3..40),
    ) {
        let (s, c) = dir.sin_cos();
        let pts: Vec<Point2> = ts.iter().map(|t| Point2::new(x0 + t * c, y0 + t * s)).collect();
        prop_assert!(fit_circle(&pts).is_none(), "{:?}", fit_circle(&pts));
    }
}

fn headings_differ_by_pi(a: f64, b: f64) -> bool {
    (wrap_angle(a - b).abs() - PI).abs() < 1e-12
}

proptest! {
    #[test]
    fn solve3_agrees_with_lu(m in proptest::array::uniform9(-10.0f64..10.0), b in proptest::array::uniform3(-10.0f64..10.0)) {
        let mut a = Matrix3::from_row_slice(&m);
        a += Matrix3::identity() * 40.0; // diagonally dominant, as the simulator's systems
        let b = Vector3::from_row_slice(&b);
        let x = solve3(a, b).unwrap();
        let lu = a.lu().solve(&b).unwrap();
        prop_assert!((x - lu).norm() <= 1e-12 * (1.0 + lu.norm()), "{x} vs {lu}");
    }
}
