//! Poses, the motion primitives of Eq. 6 and the adaptive bounding box (paper §5,
//! docs/algorithms.md#eq-6-primitives), with exact collision tests against circles and the arena
//! walls.
//!
//! # Sign convention (checked, and kept everywhere in this crate)
//!
//! Headings are CCW from +x and the centroid moves along `(cos theta, sin theta)`. A positive
//! turning angle `alpha` turns CCW (left): `theta' = theta + alpha`, exactly as Eq. 6 writes it.
//! Eq. 6 as printed, `x' = x + r(sin theta - sin theta')`, `y' = y + r(cos theta' - cos theta)`
//! with `r = v dt / alpha`, displaces the centroid by `-v dt (cos theta, sin theta)` in the limit
//! alpha -> 0: taken literally, the robot drives *backwards* (tail first) while its heading turns
//! CCW, and the start poses of fig9/fig10a/fig10b (0.4-0.6 m in front of a wall, facing away from
//! it, with a 0.76 m turning radius) would be infeasible. The position terms are therefore used
//! with the opposite sign of `r` (the forward-driving circle, see [`step_pose`]); the heading update
//! and the meaning of positive alpha are the paper's. The straight primitive alpha = 0 is the limit:
//! a segment of length `v dt` along theta (docs/algorithms.md#eq-6-primitives).
//! `tests::printed_eq6_drives_backwards` pins the finding.

use std::f64::consts::{PI, TAU};

use srs_scenario::Arena;

/// A centroid pose: m, m, rad (CCW from +x): srs-geom's pose ([`Pose::reversed`] is the
/// backward tree's root, docs/algorithms.md#bidirectional-search).
pub use srs_geom::Pose2 as Pose;
/// Wrap an angle into (-pi, pi]: srs-geom's, the one wrap of the system.
pub use srs_geom::wrap_angle;

/// `a` modulo 2 pi into [0, 2 pi). The search only ever sees angles a few turns from the range,
/// where two subtractions beat `fmod` by an order of magnitude.
pub fn mod_tau(a: f64) -> f64 {
    if (-2.0 * TAU..3.0 * TAU).contains(&a) {
        let mut w = a;
        while w < 0.0 {
            w += TAU;
        }
        while w >= TAU {
            w -= TAU;
        }
        w
    } else if a.is_finite() {
        a.rem_euclid(TAU)
    } else {
        a
    }
}

/// Whether headings `a` and `b` are within `tol` of opposite (the paper's "difference close to pi").
pub fn headings_opposite(a: f64, b: f64, tol: f64) -> bool {
    wrap_angle(a - b - PI).abs() <= tol
}

/// Eq. 6: the pose after holding turning angle `alpha` while driving arc length `len` (= v dt).
/// Forward-driving form, see the module docs for the sign of the position terms.
pub fn step_pose(p: Pose, alpha: f64, len: f64) -> Pose {
    let (s0, c0) = p.theta.sin_cos();
    let (dx, dy) = local_displacement(alpha, len);
    Pose::new(
        p.x + c0 * dx - s0 * dy,
        p.y + s0 * dx + c0 * dy,
        wrap_angle(p.theta + alpha),
    )
}

/// Displacement of one primitive in the frame of its start pose (x ahead, y left).
pub fn local_displacement(alpha: f64, len: f64) -> (f64, f64) {
    if alpha.abs() < 1e-12 {
        return (len, 0.0);
    }
    // Eq. 6 with theta = 0: r = len/alpha; x' = r sin(alpha), y' = r (1 - cos(alpha)).
    let r = len / alpha;
    (r * alpha.sin(), r * (1.0 - alpha.cos()))
}

/// Eq. 6 exactly as printed in the paper (kept only to document its sign, see the module docs).
pub fn step_pose_as_printed(p: Pose, alpha: f64, len: f64) -> Pose {
    let t1 = p.theta + alpha;
    if alpha.abs() < 1e-12 {
        return Pose::new(p.x - len * p.theta.cos(), p.y - len * p.theta.sin(), t1);
    }
    let r = len / alpha;
    Pose::new(
        r * (p.theta.sin() - t1.sin()) + p.x,
        r * (t1.cos() - p.theta.cos()) + p.y,
        t1,
    )
}

/// The adaptive bounding box of one primitive (docs/algorithms.md#adaptive-bounding-box): the
/// centroid arc shifted by `w_left` and `w_right` about the same centre of curvature, closed by the
/// segments perpendicular to the heading at both ends; a rectangle for a straight primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    /// Straight: `u` in [0, len] along `dir` from `origin`, `v` in [-w_right, w_left] to the left.
    Rect {
        origin: [f64; 2],
        dir: [f64; 2],
        len: f64,
        w_left: f64,
        w_right: f64,
    },
    /// Annular sector about `center`: radius in [r_in, r_out], polar angle from the direction
    /// `u0` over the signed sweep `sweep` (= alpha, |sweep| <= pi) to the direction `u1`.
    Sector {
        center: [f64; 2],
        r_in: f64,
        r_out: f64,
        sweep: f64,
        u0: [f64; 2],
        u1: [f64; 2],
    },
}

/// Axis-aligned bounds `[min_x, min_y, max_x, max_y]`.
pub type Aabb = [f64; 4];

impl Footprint {
    /// The box swept from pose `p` by turning angle `alpha` (|alpha| <= pi) over arc length
    /// `len`. The inner side must stay short of the centre of curvature (`Problem::validate` and
    /// the scenario check it); beyond, the concentric-arc box no longer covers the body.
    pub fn new(p: Pose, alpha: f64, len: f64, w_left: f64, w_right: f64) -> Self {
        let (s, c) = p.theta.sin_cos();
        if alpha.abs() < 1e-9 {
            return Footprint::Rect {
                origin: [p.x, p.y],
                dir: [c, s],
                len,
                w_left,
                w_right,
            };
        }
        // Signed radius: the centre of curvature lies rho along the left normal (-s, c).
        let rho = len / alpha;
        let center = [p.x - rho * s, p.y + rho * c];
        let radius = rho.abs();
        let (r_in, r_out) = if alpha > 0.0 {
            (radius - w_left, radius + w_right)
        } else {
            (radius - w_right, radius + w_left)
        };
        let u0 = [(p.x - center[0]) / radius, (p.y - center[1]) / radius];
        let (sa, ca) = alpha.sin_cos();
        Footprint::Sector {
            center,
            r_in: r_in.max(0.0),
            r_out,
            sweep: alpha,
            u0,
            u1: [ca * u0[0] - sa * u0[1], sa * u0[0] + ca * u0[1]],
        }
    }

    /// This footprint moved rigidly: rotated by the angle whose (sin, cos) is `sc`, then
    /// translated by `(x, y)`. Lets the search transform precomputed primitive boxes instead of
    /// rebuilding them (no trigonometry per child).
    pub fn transformed(&self, x: f64, y: f64, sc: (f64, f64)) -> Self {
        let (s, c) = sc;
        let rot = |v: [f64; 2]| [c * v[0] - s * v[1], s * v[0] + c * v[1]];
        let mv = |v: [f64; 2]| {
            let r = rot(v);
            [r[0] + x, r[1] + y]
        };
        match *self {
            Footprint::Rect {
                origin,
                dir,
                len,
                w_left,
                w_right,
            } => Footprint::Rect {
                origin: mv(origin),
                dir: rot(dir),
                len,
                w_left,
                w_right,
            },
            Footprint::Sector {
                center,
                r_in,
                r_out,
                sweep,
                u0,
                u1,
            } => Footprint::Sector {
                center: mv(center),
                r_in,
                r_out,
                sweep,
                u0: rot(u0),
                u1: rot(u1),
            },
        }
    }

    /// Euclidean distance from point `q` to the footprint (0 inside). Exact: radial distance to
    /// the arc centre inside the angular span, else the distance to the nearer end segment.
    pub fn distance_to_point(&self, q: [f64; 2]) -> f64 {
        match *self {
            Footprint::Rect {
                origin,
                dir,
                len,
                w_left,
                w_right,
            } => {
                let dx = q[0] - origin[0];
                let dy = q[1] - origin[1];
                let u = dx * dir[0] + dy * dir[1];
                let v = -dx * dir[1] + dy * dir[0];
                let du = (-u).max(u - len).max(0.0);
                let dv = (-w_right - v).max(v - w_left).max(0.0);
                (du * du + dv * dv).sqrt()
            }
            Footprint::Sector {
                center,
                r_in,
                r_out,
                sweep,
                u0,
                u1,
                ..
            } => {
                let d = [q[0] - center[0], q[1] - center[1]];
                let rq = (d[0] * d[0] + d[1] * d[1]).sqrt();
                if in_span(d, u0, u1, sweep) {
                    (r_in - rq).max(rq - r_out).max(0.0)
                } else {
                    seg_dist(d, u0, r_in, r_out).min(seg_dist(d, u1, r_in, r_out))
                }
            }
        }
    }

    /// Whether the footprint overlaps the disc (`center`, `radius`); touching counts as free.
    pub fn hits_circle(&self, center: [f64; 2], radius: f64) -> bool {
        self.distance_to_point(center) < radius
    }

    /// Exact axis-aligned bounds.
    pub fn aabb(&self) -> Aabb {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut add = |x: f64, y: f64| {
            b[0] = b[0].min(x);
            b[1] = b[1].min(y);
            b[2] = b[2].max(x);
            b[3] = b[3].max(y);
        };
        match *self {
            Footprint::Rect {
                origin,
                dir,
                len,
                w_left,
                w_right,
            } => {
                let n = [-dir[1], dir[0]];
                for u in [0.0, len] {
                    for v in [w_left, -w_right] {
                        add(
                            origin[0] + u * dir[0] + v * n[0],
                            origin[1] + u * dir[1] + v * n[1],
                        );
                    }
                }
            }
            Footprint::Sector {
                center,
                r_in,
                r_out,
                sweep,
                u0,
                u1,
                ..
            } => {
                for u in [u0, u1] {
                    for r in [r_in, r_out] {
                        add(center[0] + r * u[0], center[1] + r * u[1]);
                    }
                }
                // The outer arc bulges past the corners where it crosses an axis direction.
                for a in [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]] {
                    if in_span(a, u0, u1, sweep) {
                        add(center[0] + r_out * a[0], center[1] + r_out * a[1]);
                    }
                }
            }
        }
        b
    }

    /// Whether the whole footprint lies inside the arena rectangle (walls are impassable).
    pub fn inside_arena(&self, arena: &Arena) -> bool {
        let b = self.aabb();
        b[0] >= arena.min[0] && b[1] >= arena.min[1] && b[2] <= arena.max[0] && b[3] <= arena.max[1]
    }

    /// Whether point `q` lies in the footprint.
    pub fn contains(&self, q: [f64; 2]) -> bool {
        self.distance_to_point(q) == 0.0
    }

    /// Boundary as a closed polyline with about `n` points per arc (for drawing).
    pub fn outline(&self, n: usize) -> Vec<[f64; 2]> {
        match *self {
            Footprint::Rect {
                origin,
                dir,
                len,
                w_left,
                w_right,
            } => {
                let nl = [-dir[1], dir[0]];
                let p = |u: f64, v: f64| {
                    [
                        origin[0] + u * dir[0] + v * nl[0],
                        origin[1] + u * dir[1] + v * nl[1],
                    ]
                };
                vec![
                    p(0.0, -w_right),
                    p(len, -w_right),
                    p(len, w_left),
                    p(0.0, w_left),
                    p(0.0, -w_right),
                ]
            }
            Footprint::Sector {
                center,
                r_in,
                r_out,
                sweep,
                u0,
                ..
            } => {
                let n = n.max(2);
                let phi0 = u0[1].atan2(u0[0]);
                let at = |r: f64, t: f64| {
                    let a = phi0 + sweep * t;
                    [center[0] + r * a.cos(), center[1] + r * a.sin()]
                };
                let mut v: Vec<_> = (0..=n).map(|i| at(r_out, i as f64 / n as f64)).collect();
                v.extend((0..=n).rev().map(|i| at(r_in, i as f64 / n as f64)));
                v.push(v[0]);
                v
            }
        }
    }
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Whether direction `d` lies in the angular span from `u0` sweeping `sweep` (0 < |sweep| <= pi)
/// to `u1`. With the angle phi from u0 to d measured in the sweep direction, the first cross
/// product is >= 0 iff phi is in [0, pi] and the second iff (|sweep| - phi) mod 2pi is in [0, pi];
/// for |sweep| <= pi both hold exactly when phi is in [0, |sweep|].
fn in_span(d: [f64; 2], u0: [f64; 2], u1: [f64; 2], sweep: f64) -> bool {
    let s = sweep.signum();
    s * cross(u0, d) >= 0.0 && s * cross(d, u1) >= 0.0
}

/// Distance from `d` (relative to the centre) to the radial segment [r_in, r_out] along `u`.
fn seg_dist(d: [f64; 2], u: [f64; 2], r_in: f64, r_out: f64) -> f64 {
    let t = (d[0] * u[0] + d[1] * u[1]).clamp(r_in, r_out);
    let (ex, ey) = (d[0] - t * u[0], d[1] - t * u[1]);
    (ex * ex + ey * ey).sqrt()
}

/// The segment across the body at a pose (the box's end cap), for start/goal checks.
pub fn pose_cap(p: Pose, w_left: f64, w_right: f64) -> Footprint {
    Footprint::Rect {
        origin: [p.x, p.y],
        dir: [p.theta.cos(), p.theta.sin()],
        len: 0.0,
        w_left,
        w_right,
    }
}

/// The arena and circular obstacles a footprint is checked against.
#[derive(Debug, Clone)]
pub struct World {
    pub arena: Arena,
    /// `(x, y, radius)` per obstacle.
    pub circles: Vec<[f64; 3]>,
}

impl World {
    pub fn new(arena: Arena, obstacles: &[srs_scenario::Obstacle]) -> Self {
        Self {
            arena,
            circles: obstacles
                .iter()
                .map(|o| [o.center[0], o.center[1], o.radius()])
                .collect(),
        }
    }

    /// Exact test of one footprint against every obstacle and the walls.
    pub fn collides(&self, f: &Footprint) -> bool {
        !f.inside_arena(&self.arena)
            || self
                .circles
                .iter()
                .any(|c| f.hits_circle([c[0], c[1]], c[2]))
    }

    /// Obstacles that can touch anything within `reach` of `p` (a cheap prefilter per expansion).
    pub fn near(&self, p: [f64; 2], reach: f64, out: &mut Vec<[f64; 3]>) {
        out.clear();
        for c in &self.circles {
            let r = reach + c[2];
            let dx = c[0] - p[0];
            let dy = c[1] - p[1];
            if dx * dx + dy * dy < r * r {
                out.push(*c);
            }
        }
    }

    /// Whether everything within `reach` of `p` is inside the arena (walls cannot be hit).
    pub fn clear_of_walls(&self, p: [f64; 2], reach: f64) -> bool {
        p[0] - reach >= self.arena.min[0]
            && p[1] - reach >= self.arena.min[1]
            && p[0] + reach <= self.arena.max[0]
            && p[1] + reach <= self.arena.max[1]
    }
}

/// The paper's ArcDistance(P, T) (h-score, §5): length of the circular arc leaving P tangent to its
/// heading and passing through T, `d beta / sin beta` (d when beta = 0), capped at `cap`.
pub fn arc_distance(p: Pose, t: [f64; 2], cap: f64) -> f64 {
    let dx = t[0] - p.x;
    let dy = t[1] - p.y;
    let d = dx.hypot(dy);
    if d == 0.0 {
        return 0.0;
    }
    let beta = wrap_angle(dy.atan2(dx) - p.theta);
    let s = beta.sin();
    if beta.abs() < 1e-9 {
        return d;
    }
    if s.abs() < 1e-12 {
        return cap;
    }
    (d * beta / s).min(cap)
}

#[cfg(test)]
mod tests;
