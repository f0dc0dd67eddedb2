use super::*;
use parry2d_f64::math::{Isometry, Point, Vector};
use parry2d_f64::query;
use parry2d_f64::shape::{Ball, ConvexPolygon, Cuboid};
use proptest::prelude::*;

fn close(a: f64, b: f64, eps: f64) -> bool {
    (a - b).abs() <= eps
}

#[test]
fn printed_eq6_drives_backwards() {
    let p = Pose::new(1.0, 2.0, 0.3);
    for alpha in [0.2, -0.2, 1.0, 0.0] {
        let ours = step_pose(p, alpha, 0.2);
        let printed = step_pose_as_printed(p, alpha, 0.2);
        // Same heading update; displacement exactly reversed.
        assert!(close(wrap_angle(ours.theta - printed.theta), 0.0, 1e-12));
        assert!(close(printed.x - p.x, -(ours.x - p.x), 1e-12));
        assert!(close(printed.y - p.y, -(ours.y - p.y), 1e-12));
    }
    // Ours: theta = 0, alpha > 0 goes ahead (+x) and turns left (+y, theta up).
    let q = step_pose(Pose::default(), 0.3, 1.0);
    assert!(q.x > 0.9 && q.y > 0.0 && q.theta > 0.0);
    // Printed: the same alpha moves the centroid behind and to the right.
    let r = step_pose_as_printed(Pose::default(), 0.3, 1.0);
    assert!(r.x < 0.0 && r.y < 0.0);
}

#[test]
fn straight_is_the_limit() {
    let p = Pose::new(0.5, -0.5, 2.0);
    let s = step_pose(p, 0.0, 0.2);
    let e = step_pose(p, 1e-7, 0.2);
    assert!(s.distance(&e) < 1e-8);
    assert!(close(s.x, 0.5 + 0.2 * 2.0f64.cos(), 1e-15));
}

#[test]
fn wrap_and_mod() {
    for a in [-100.0, -7.0, -PI, -1.0, 0.0, 1.0, PI, 4.0, 7.0, 100.0] {
        let w = wrap_angle(a);
        assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
        assert!(close(
            (w - a).rem_euclid(TAU).min(TAU - (w - a).rem_euclid(TAU)),
            0.0,
            1e-9
        ));
        let m = mod_tau(a);
        assert!((0.0..TAU).contains(&m));
    }
    assert!(mod_tau(f64::NAN).is_nan());
}

#[test]
fn arc_distance_cases() {
    let p = Pose::new(0.0, 0.0, 0.0);
    assert!(close(arc_distance(p, [2.0, 0.0], 1e4), 2.0, 1e-12));
    // Target straight to the left: a half circle over the chord.
    assert!(close(arc_distance(p, [0.0, 1.0], 1e4), PI / 2.0, 1e-12));
    assert_eq!(arc_distance(p, [-1.0, 0.0], 1e4), 1e4);
    assert_eq!(arc_distance(p, [0.0, 0.0], 1e4), 0.0);
}

#[test]
fn rect_matches_parry() {
    let f = Footprint::new(Pose::new(1.0, 1.0, 0.7), 0.0, 0.4, 0.05, 0.02);
    let cub = Cuboid::new(Vector::new(0.2, 0.035));
    // Box centre: 0.2 ahead, (0.05 - 0.02)/2 to the left.
    let (s, c) = 0.7f64.sin_cos();
    let cx = 1.0 + 0.2 * c - 0.015 * s;
    let cy = 1.0 + 0.2 * s + 0.015 * c;
    let iso = Isometry::new(Vector::new(cx, cy), 0.7);
    for i in 0..40 {
        for j in 0..40 {
            let q = [0.6 + 0.02 * f64::from(i), 0.6 + 0.02 * f64::from(j)];
            let ball = Ball::new(0.0);
            let d = query::distance(&iso, &cub, &Isometry::translation(q[0], q[1]), &ball).unwrap();
            assert!(close(f.distance_to_point(q), d, 1e-9), "{q:?}");
        }
    }
}

/// The sector as convex quads (one per angular slice): a parry-built stand-in, exact up to the
/// sagitta of a slice.
fn sector_quads(f: &Footprint, n: usize) -> (Vec<ConvexPolygon>, f64) {
    let Footprint::Sector {
        center,
        r_in,
        r_out,
        sweep,
        u0,
        ..
    } = *f
    else {
        unreachable!()
    };
    let phi0 = u0[1].atan2(u0[0]);
    let at = |r: f64, t: f64| {
        let a = phi0 + sweep * t;
        Point::new(center[0] + r * a.cos(), center[1] + r * a.sin())
    };
    let quads = (0..n)
        .map(|k| {
            let (t0, t1) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            ConvexPolygon::from_convex_hull(&[
                at(r_in, t0),
                at(r_out, t0),
                at(r_out, t1),
                at(r_in, t1),
            ])
            .unwrap()
        })
        .collect();
    let sag = r_out * (1.0 - (sweep / n as f64 / 2.0).cos());
    (quads, sag)
}

#[test]
fn sector_matches_parry_polygons() {
    let f = Footprint::new(Pose::new(0.0, 0.0, 0.785), 1.047, 0.2, 0.015, 0.035);
    let (quads, sag) = sector_quads(&f, 400);
    let id = Isometry::identity();
    for i in 0..30 {
        for j in 0..30 {
            let q = [-0.3 + 0.02 * f64::from(i), -0.2 + 0.02 * f64::from(j)];
            let ball = Ball::new(0.0);
            let d = quads
                .iter()
                .map(|p| {
                    query::distance(&id, p, &Isometry::translation(q[0], q[1]), &ball).unwrap()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                close(f.distance_to_point(q), d, sag + 1e-9),
                "{q:?}: {} vs {d}",
                f.distance_to_point(q)
            );
        }
    }
}

#[test]
fn reversed_primitive_retraces() {
    let p = Pose::new(0.3, 0.4, 1.1);
    for a in [-0.5, 0.0, 0.25] {
        let q = step_pose(p, a, 0.2);
        let back = step_pose(q.reversed(), -a, 0.2);
        assert!(back.distance(&p.reversed()) < 1e-12);
        assert!(close(
            wrap_angle(back.theta - p.reversed().theta),
            0.0,
            1e-12
        ));
    }
}

#[test]
fn transformed_equals_rebuilt() {
    let origin = Pose::default();
    let p = Pose::new(1.5, -0.3, 2.2);
    for a in [-0.9, 0.0, 0.4] {
        let canon =
            Footprint::new(origin, a, 0.3, 0.02, 0.04).transformed(p.x, p.y, p.theta.sin_cos());
        let direct = Footprint::new(p, a, 0.3, 0.02, 0.04);
        for k in 0..50 {
            let q = [1.0 + 0.02 * f64::from(k), -0.5 + 0.015 * f64::from(k)];
            assert!(close(
                canon.distance_to_point(q),
                direct.distance_to_point(q),
                1e-12
            ));
        }
    }
}

#[test]
fn pose_cap_and_world() {
    let arena = Arena {
        min: [0.0, 0.0],
        max: [1.0, 1.0],
    };
    let w = World::new(
        arena,
        &[srs_scenario::Obstacle {
            center: [0.5, 0.5],
            diameter: 0.2,
        }],
    );
    assert!(w.collides(&pose_cap(Pose::new(0.5, 0.35, 0.0), 0.06, 0.06)));
    assert!(!w.collides(&pose_cap(Pose::new(0.5, 0.3, 0.0), 0.06, 0.06)));
    // A cap sticking through the wall.
    assert!(w.collides(&pose_cap(Pose::new(0.5, 0.03, 0.0), 0.02, 0.05)));
    assert!(!w.collides(&pose_cap(Pose::new(0.5, 0.03, 0.0), 0.02, 0.02)));
}

fn samples(f: &Footprint) -> (Vec<[f64; 2]>, f64) {
    const NR: usize = 30;
    const NA: usize = 300;
    match *f {
        Footprint::Rect {
            origin,
            dir,
            len,
            w_left,
            w_right,
        } => {
            let n = [-dir[1], dir[0]];
            let mut v = Vec::new();
            for i in 0..=NA {
                for j in 0..=NR {
                    let u = len * i as f64 / NA as f64;
                    let s = -w_right + (w_left + w_right) * j as f64 / NR as f64;
                    v.push([
                        origin[0] + u * dir[0] + s * n[0],
                        origin[1] + u * dir[1] + s * n[1],
                    ]);
                }
            }
            let h = (len / NA as f64).hypot((w_left + w_right) / NR as f64);
            (v, h)
        }
        Footprint::Sector {
            center,
            r_in,
            r_out,
            sweep,
            u0,
            ..
        } => {
            let phi0 = u0[1].atan2(u0[0]);
            let mut v = Vec::new();
            for i in 0..=NA {
                let a = phi0 + sweep * i as f64 / NA as f64;
                for j in 0..=NR {
                    let r = r_in + (r_out - r_in) * j as f64 / NR as f64;
                    v.push([center[0] + r * a.cos(), center[1] + r * a.sin()]);
                }
            }
            let h = ((r_out - r_in) / NR as f64).hypot(r_out * sweep.abs() / NA as f64);
            (v, h)
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// The exact distance agrees with dense sampling of the footprint: never more than the nearest
    /// sample, never less than it by more than the sampling spacing. Hence the circle test
    /// (distance < radius) agrees with sampling outside a band of that width.
    #[test]
    fn exact_distance_agrees_with_sampling(
        x in -1.0..1.0f64, y in -1.0..1.0f64, th in -4.0..4.0f64,
        alpha in -3.1..3.1f64, len in 0.05..0.5f64, wl in 0.0..0.08f64, wr in 0.0..0.08f64,
        qx in -1.5..1.5f64, qy in -1.5..1.5f64, rad in 0.01..0.3f64,
    ) {
        let radius = len / alpha.abs().max(1e-9);
        prop_assume!(wl.max(wr) < radius);
        let f = Footprint::new(Pose::new(x, y, th), alpha, len, wl, wr);
        let (pts, h) = samples(&f);
        let q = [qx, qy];
        let exact = f.distance_to_point(q);
        let sampled = pts.iter().map(|p| (p[0] - q[0]).hypot(p[1] - q[1])).fold(f64::INFINITY, f64::min);
        prop_assert!(exact <= sampled + 1e-9, "exact {} > sampled {}", exact, sampled);
        prop_assert!(sampled <= exact + h + 1e-9, "sampled {} > exact {} + {}", sampled, exact, h);
        if sampled + 1e-9 < rad {
            prop_assert!(f.hits_circle(q, rad));
        }
        if exact > rad {
            prop_assert!(pts.iter().all(|p| (p[0] - q[0]).hypot(p[1] - q[1]) >= rad));
        }
        // The bounds are exact: they hold every sample and each is reached within the spacing.
        let b = f.aabb();
        for p in &pts {
            prop_assert!(p[0] >= b[0] - 1e-9 && p[1] >= b[1] - 1e-9 && p[0] <= b[2] + 1e-9 && p[1] <= b[3] + 1e-9);
        }
        let minx = pts.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        let maxy = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        prop_assert!(minx - b[0] <= h + 1e-9 && b[3] - maxy <= h + 1e-9);
    }

    /// The box contains the centroid arc it was built around.
    #[test]
    fn box_contains_centroid_arc(
        th in -4.0..4.0f64, alpha in -3.1..3.1f64, len in 0.05..0.5f64,
        wl in 0.0..0.08f64, wr in 0.0..0.08f64,
    ) {
        let radius = len / alpha.abs().max(1e-9);
        prop_assume!(wl.max(wr) < radius);
        let p = Pose::new(0.2, -0.1, th);
        let f = Footprint::new(p, alpha, len, wl, wr);
        for k in 0..=50 {
            let t = k as f64 / 50.0;
            let q = step_pose(p, alpha * t, len * t);
            prop_assert!(f.distance_to_point([q.x, q.y]) < 1e-9, "t {} d {}", t, f.distance_to_point([q.x, q.y]));
        }
        // And the swept body's lateral extent: the points w_L to the left and w_R to the right.
        let mid = step_pose(p, alpha * 0.5, len * 0.5);
        let (s, c) = mid.theta.sin_cos();
        for (side, w) in [(1.0, wl), (-1.0, wr)] {
            let q = [mid.x - side * (w * 0.999) * s, mid.y + side * (w * 0.999) * c];
            prop_assert!(f.distance_to_point(q) < 1e-9);
        }
    }

    /// Mirroring the world across the start heading line maps the box of alpha with sides
    /// (w_L, w_R) onto the box of -alpha with sides (w_R, w_L).
    #[test]
    fn mirror_symmetry_in_alpha(
        alpha in -3.1..3.1f64, len in 0.05..0.5f64, wl in 0.0..0.08f64, wr in 0.0..0.08f64,
        qx in -1.0..1.0f64, qy in -1.0..1.0f64,
    ) {
        let radius = len / alpha.abs().max(1e-9);
        prop_assume!(wl.max(wr) < radius);
        let o = Pose::default();
        let f = Footprint::new(o, alpha, len, wl, wr);
        let g = Footprint::new(o, -alpha, len, wr, wl);
        prop_assert!((f.distance_to_point([qx, qy]) - g.distance_to_point([qx, -qy])).abs() < 1e-9);
        let a = step_pose(o, alpha, len);
        let b = step_pose(o, -alpha, len);
        prop_assert!((a.x - b.x).abs() < 1e-12 && (a.y + b.y).abs() < 1e-12 && (a.theta + b.theta).abs() < 1e-12);
    }

    #[test]
    fn linear_box_model_is_mirror_symmetric(alpha in -1.0..1.0f64) {
        let m = srs_scenario::BoxModel::Linear { width: 0.05, max_shift: 0.01 };
        let (l, r) = m.sides(alpha, 1.0);
        let (l2, r2) = m.sides(-alpha, 1.0);
        prop_assert!((l - r2).abs() < 1e-15 && (r - l2).abs() < 1e-15);
        prop_assert!((l + r - 0.05).abs() < 1e-15);
    }
}
