//! The planar geometry vocabulary of the base station, over nalgebra: the centroid pose, the one
//! angle wrap, the least-squares circle fit and the small linear solves.
//!
//! `no_std` (nalgebra with default features off, `libm` for the math), so the firmware could link
//! it; nothing here allocates.
//!
//! # Why a thin `Pose2` and not `Isometry2` as the stored pose
//!
//! The planner, the simulator and the scenario files speak of a pose as `(x, y, theta)` with
//! `theta` a number the paper's equations use directly (Eq. 6: `theta' = theta + alpha`); the wire
//! `srs_msgs::Pose` carries the same three numbers. An `Isometry2` stores the heading as a unit
//! complex `(cos theta, sin theta)`: converting every step would cost a `sin_cos` and an `atan2`
//! and change results in the last bits, so the search, the simulator and the recorded runs would
//! no longer be reproducible against earlier releases. [`Pose2`] therefore keeps the three numbers
//! and converts to and from nalgebra at one boundary ([`Pose2::to_isometry`], [`Pose2::position`],
//! the `From` impls) where rigid-motion algebra is wanted. Points and vectors are nalgebra's own
//! ([`Point2`], [`Vector2`]).
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]

use core::f64::consts::{PI, TAU};

pub use nalgebra;

/// A planar vector [m] (or [m/s]).
pub type Vector2 = nalgebra::Vector2<f64>;
/// A planar point [m].
pub type Point2 = nalgebra::Point2<f64>;
/// A planar rigid motion (rotation then translation).
pub type Isometry2 = nalgebra::Isometry2<f64>;
/// A 3×3 matrix.
pub type Matrix3 = nalgebra::Matrix3<f64>;
/// A 3-vector.
pub type Vector3 = nalgebra::Vector3<f64>;

/// Wraps an angle into (−π, π], the one range every heading in the system uses.
///
/// Why this range: it is the range of `atan2`, so a heading computed from a direction and a
/// heading integrated and wrapped compare without a seam; it is symmetric, so a difference of two
/// headings wrapped with it is the signed turn from one to the other (left positive), which the
/// tracker's steering, the sensing yaw rate and the studies' accumulated turn need; and exactly one
/// of ±π belongs to it, so `wrap_angle(wrap_angle(a)) == wrap_angle(a)`. The wire `Pose` documents
/// the same range. Reductions for another purpose (the planner's heading bins in [0, 2π)) are not
/// wraps of a heading and stay with their user.
///
/// Exact for angles already in range (returned unchanged, bit for bit); one exact subtraction for
/// angles less than a turn outside it (what integrating a heading by one step produces); `fmod`
/// beyond. Non-finite input is returned as is.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        a
    } else if a > PI && a < TAU {
        // a % TAU == a here: the general branch below would subtract TAU once, exactly this.
        a - TAU
    } else if a <= -PI && a > -TAU {
        a + TAU
    } else if a.is_finite() {
        let mut w = a % TAU;
        if w <= -PI {
            w += TAU;
        } else if w > PI {
            w -= TAU;
        }
        w
    } else {
        a
    }
}

/// A centroid pose in the world frame: position [m], heading `theta` [rad], counter-clockwise
/// from +x along the body axis towards the head. Headings produced by this crate are in (−π, π]
/// (see [`wrap_angle`]); a pose built by hand may hold any finite angle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Pose2 {
    /// m
    pub x: f64,
    /// m
    pub y: f64,
    /// rad
    pub theta: f64,
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// The position as a point.
    pub fn position(&self) -> Point2 {
        Point2::new(self.x, self.y)
    }

    /// The unit vector along the heading.
    pub fn heading_vector(&self) -> Vector2 {
        Vector2::new(libm::cos(self.theta), libm::sin(self.theta))
    }

    /// The same position facing the other way, heading wrapped.
    pub fn reversed(self) -> Self {
        Self::new(self.x, self.y, wrap_angle(self.theta + PI))
    }

    /// Euclidean distance between the positions, m.
    pub fn distance(&self, other: &Pose2) -> f64 {
        let (dx, dy) = (self.x - other.x, self.y - other.y);
        libm::sqrt(dx * dx + dy * dy)
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }

    /// The rigid motion from the body frame (x ahead, y left) to the world.
    pub fn to_isometry(&self) -> Isometry2 {
        Isometry2::new(Vector2::new(self.x, self.y), self.theta)
    }

    /// The pose of a rigid motion; the heading comes back in (−π, π].
    pub fn from_isometry(iso: &Isometry2) -> Self {
        let t = iso.translation.vector;
        Self::new(t.x, t.y, wrap_angle(iso.rotation.angle()))
    }
}

impl From<Pose2> for Isometry2 {
    fn from(p: Pose2) -> Self {
        p.to_isometry()
    }
}

impl From<Isometry2> for Pose2 {
    fn from(iso: Isometry2) -> Self {
        Self::from_isometry(&iso)
    }
}

/// A circle: centre [m] and radius [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Point2,
    pub radius: f64,
}

/// Least-squares circle through points (Kåsa fit, about the centroid): `None` for fewer than three
/// points, for (nearly) collinear points, or when the result is not finite.
///
/// Collinear means the 2×2 scatter matrix of the centred points is singular: its determinant is
/// below `1e-18` m⁴ or below `1e-10` of the product of its diagonal (scale-free, so a long
/// straight run is rejected as surely as a short one).
pub fn fit_circle(pts: &[Point2]) -> Option<Circle> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.x).sum::<f64>() / n,
        pts.iter().map(|p| p.y).sum::<f64>() / n,
    );
    let (mut suu, mut svv, mut suv, mut suuu, mut svvv, mut suvv, mut svuu) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        let (u, v) = (p.x - mx, p.y - my);
        suu += u * u;
        svv += v * v;
        suv += u * v;
        suuu += u * u * u;
        svvv += v * v * v;
        suvv += u * v * v;
        svuu += v * u * u;
    }
    // The normal equations [suu suv; suv svv] (uc, vc) = (a, b); Cramer's rule on 2×2.
    let det = suu * svv - suv * suv;
    if !(det.abs() >= 1e-18 && det.abs() > 1e-10 * suu * svv) {
        return None;
    }
    let (a, b) = (0.5 * (suuu + suvv), 0.5 * (svvv + svuu));
    let uc = (a * svv - b * suv) / det;
    let vc = (b * suu - a * suv) / det;
    let r = libm::sqrt(uc * uc + vc * vc + (suu + svv) / n);
    let c = Circle {
        center: Point2::new(uc + mx, vc + my),
        radius: r,
    };
    (c.center.x.is_finite() && c.center.y.is_finite() && r.is_finite()).then_some(c)
}

/// Solves `a x = b` for a 3×3 system by Cramer's rule on nalgebra's closed-form determinant;
/// `None` if `a` is singular (`|det| < 1e-300` or not finite) or the solution is not finite.
///
/// Cramer and not `a.lu().solve(&b)`: the simulator's Newton step calls this every iteration of
/// every 1 ms step, and these are the exact operations the simulator has always done (the same
/// products in the same order), so its trajectories stay reproducible to the last bit; LU with
/// partial pivoting changes them in the 16th digit. The simulator's systems carry the mass and
/// inertia on the diagonal, well conditioned, where Cramer loses nothing to pivoting.
pub fn solve3(a: Matrix3, b: Vector3) -> Option<Vector3> {
    let d = a.determinant();
    if !d.is_finite() || d.abs() < 1e-300 {
        return None;
    }
    let col = |k: usize| {
        let mut m = a;
        m.set_column(k, &b);
        m.determinant() / d
    };
    let x = Vector3::new(col(0), col(1), col(2));
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests;
