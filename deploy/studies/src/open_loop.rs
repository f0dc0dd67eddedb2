//! What an open-loop run of the simulator did (`srs sim`): a pure function of its sampled
//! centroid path.

use srs_sim::Pose;

/// What one open-loop run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    pub duration: f64,
    pub path_length: f64,
    pub displacement: f64,
    pub mean_speed: f64,
    pub heading_change: f64,
}

/// Path length, displacement, speed and heading change of a sampled centroid trajectory.
pub fn summarize(samples: &[(f64, Pose)]) -> RunSummary {
    let mut s = RunSummary {
        duration: 0.0,
        path_length: 0.0,
        displacement: 0.0,
        mean_speed: 0.0,
        heading_change: 0.0,
    };
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return s;
    };
    s.duration = last.0 - first.0;
    let mut turn = 0.0;
    for w in samples.windows(2) {
        let (a, b) = (w[0].1, w[1].1);
        s.path_length += ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt();
        turn += srs_msgs::wrap_angle(b.theta - a.theta);
    }
    s.displacement = ((last.1.x - first.1.x).powi(2) + (last.1.y - first.1.y).powi(2)).sqrt();
    s.mean_speed = if s.duration > 0.0 {
        s.path_length / s.duration
    } else {
        0.0
    };
    s.heading_change = turn;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_circle_is_measured() {
        // Radius 1, counter-clockwise from (1, 0) heading +y to (0, 1) heading -x, in 10 s.
        let samples: Vec<(f64, Pose)> = (0..=90)
            .map(|k| {
                let a = (k as f64).to_radians();
                let pose = Pose {
                    x: a.cos(),
                    y: a.sin(),
                    theta: a + std::f64::consts::FRAC_PI_2,
                };
                (k as f64 / 9.0, pose)
            })
            .collect();
        let s = summarize(&samples);
        assert!((s.duration - 10.0).abs() < 1e-12);
        assert!(
            (s.path_length - std::f64::consts::FRAC_PI_2).abs() < 1e-4,
            "{s:?}"
        );
        assert!((s.displacement - 2f64.sqrt()).abs() < 1e-12);
        assert!((s.heading_change - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((s.mean_speed - s.path_length / 10.0).abs() < 1e-12);
        assert_eq!(summarize(&[]).path_length, 0.0);
    }
}
