//! The CSV files of a navigation run, as text: pure functions of the recorded messages.

use super::score::secs;
use srs_msgs::{GaitCommand, MocapFrame, SnakeState, Steering};
use std::fmt::Write as _;

/// `state.csv`: the centroid pose, speed and bending angles over time.
pub fn state_csv(states: &[SnakeState]) -> String {
    let mut trace = String::from("t_s,x_m,y_m,theta_rad,speed_mps,angle0,angle1,angle2,angle3\n");
    for s in states {
        let _ = writeln!(
            trace,
            "{:.4},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4}",
            secs(s.header.stamp_ns),
            s.pose.x,
            s.pose.y,
            s.pose.theta,
            s.speed,
            s.angle[0],
            s.angle[1],
            s.angle[2],
            s.angle[3]
        );
    }
    trace
}

/// `steering.csv`: what the tracker sent.
pub fn steering_csv(steering: &[Steering]) -> String {
    let mut st = String::from("t_s,phi,waypoint,cross_track_m,status\n");
    for s in steering {
        let _ = writeln!(
            st,
            "{:.4},{:.4},{},{:.4},{}",
            secs(s.header.stamp_ns),
            s.phi,
            s.waypoint,
            s.cross_track,
            s.status
        );
    }
    st
}

/// `body.csv`: the markers of every tracked mocap frame.
pub fn body_csv<'a>(mocap: impl IntoIterator<Item = &'a MocapFrame>) -> String {
    let mut body = String::from("t_s,markers_xy\n");
    for m in mocap {
        let pts: Vec<String> = m
            .markers()
            .iter()
            .map(|p| format!("{:.4} {:.4}", p[0], p[1]))
            .collect();
        let _ = writeln!(body, "{:.4},{}", secs(m.header.stamp_ns), pts.join(" "));
    }
    body
}

/// `commands.csv`: the gait commands the controller sent.
pub fn commands_csv(commands: &[GaitCommand]) -> String {
    let mut cmd = String::from(
        "t_s,phi,iteration,enable,duty_pos0,duty_neg0,duty_pos1,duty_neg1,duty_pos2,duty_neg2,duty_pos3,duty_neg3\n",
    );
    for c in commands {
        let _ = write!(
            cmd,
            "{:.4},{:.4},{},{}",
            secs(c.header.stamp_ns),
            c.phi,
            c.iteration,
            c.enable
        );
        for i in 0..4 {
            let _ = write!(cmd, ",{:.4},{:.4}", c.duty_pos[i], c.duty_neg[i]);
        }
        cmd.push('\n');
    }
    cmd
}

/// `outside.csv`: when the body was outside the boxes, and how far.
pub fn outside_csv(outside: &[(f64, f64)]) -> String {
    let mut csv = String::from("t_s,excursion_m\n");
    for (t, e) in outside {
        let _ = writeln!(csv, "{t:.4},{e:.4}");
    }
    csv
}
