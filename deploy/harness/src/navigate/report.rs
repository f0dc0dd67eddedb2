//! The navigation summary as text (what `srs navigate` prints): a pure function of the summary.

use super::Summary;
use srs_scenario::Goal;
use std::fmt::Write as _;

/// The summary as `srs navigate` prints it: one line per measure, the reason last.
pub fn summary_table(s: &Summary, goal: &Goal) -> String {
    let mut out = String::new();
    let yes = |b| if b { "yes" } else { "NO" };
    let _ = writeln!(out);
    let _ = writeln!(out, "{:<34} {}", "reached the goal", yes(s.reached));
    let _ = writeln!(out, "{:<34} {}", "tracker", s.tracker_status);
    let _ = writeln!(
        out,
        "{:<34} {:.3} m (tolerance {:.3})",
        "final position error", s.final_position_error_m, goal.position_tolerance
    );
    let _ = writeln!(
        out,
        "{:<34} {:+.3} rad (tolerance {:.3})",
        "final heading error", s.final_heading_error_rad, goal.heading_tolerance
    );
    let _ = writeln!(
        out,
        "{:<34} {:.1} s (planned {:.1} s)",
        "time to goal", s.time_to_goal_s, s.planned_time_s
    );
    let _ = writeln!(
        out,
        "{:<34} {:.2} m",
        "planned path length", s.path_length_m
    );
    let _ = writeln!(
        out,
        "{:<34} left {:.3}–{:.3} m, right {:.3}–{:.3} m ({})",
        "box sides",
        s.box_left_m[0],
        s.box_left_m[1],
        s.box_right_m[0],
        s.box_right_m[1],
        s.calibration
            .as_ref()
            .map_or("the scenario's".to_owned(), |c| format!("calibration {c}"))
    );
    let _ = writeln!(
        out,
        "{:<34} {:.3} m",
        "max cross-track error", s.max_cross_track_m
    );
    let _ = writeln!(
        out,
        "{:<34} {:.1} % of {} mocap samples",
        "whole body inside the boxes",
        s.body_inside_boxes * 100.0,
        s.mocap_samples
    );
    let _ = writeln!(
        out,
        "{:<34} {:.3} m",
        "farthest outside the boxes", s.max_excursion_m
    );
    let _ = writeln!(
        out,
        "{:<34} {}",
        "samples with a collision", s.collision_samples
    );
    if let Some(f) = &s.failure {
        let _ = writeln!(out, "{:<34} {f}", "why not");
    }
    out
}
