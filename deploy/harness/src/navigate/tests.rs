//! The score from hand-made records: no processes.

use super::score::*;
use srs_msgs::{MocapFrame, Path, PathNode, Pose, SnakeState, Steering, TrackStatus};
use srs_scenario::Scenario;
use srs_supervisor::{RunOutcome, SafeState};

fn fig10a() -> Scenario {
    Scenario::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/fig10a.toml"
    )))
    .unwrap()
}

fn ns(t: f64) -> u64 {
    (t * 1e9) as u64
}

/// A straight path along y = 0.6 from x = 0.5 to 3.3, boxes 0.1 left and 0.15 right.
fn path() -> Path {
    let nodes: Vec<PathNode> = (0..=4)
        .map(|i| PathNode {
            pose: Pose::new(0.5 + 0.7 * i as f64, 0.6, 0.0),
            t: 5.0 * i as f64,
            alpha: 0.0,
            w_left: if i < 4 { 0.1 } else { 0.0 },
            w_right: if i < 4 { 0.15 } else { 0.0 },
        })
        .collect();
    let mut p = Path::new(0, 1, &nodes).unwrap();
    p.length = 2.8;
    p
}

fn state(t: f64, x: f64, y: f64, theta: f64) -> SnakeState {
    let mut s = SnakeState::new(0, 4).unwrap();
    s.header.stamp_ns = ns(t);
    s.pose = Pose::new(x, y, theta);
    s.pose_valid = 1;
    s
}

fn steering(t: f64, status: TrackStatus, cross_track: f64) -> Steering {
    let mut s = Steering::default();
    s.header.stamp_ns = ns(t);
    s.request_id = 1;
    s.status = status as u8;
    s.cross_track = cross_track;
    s
}

fn mocap(t: f64, markers: &[[f64; 2]]) -> MocapFrame {
    let mut m = MocapFrame::new(0, markers).unwrap();
    m.header.stamp_ns = ns(t);
    m
}

/// Tracked from 1 s to 20 s, ending at (x, y, θ) with `status`; the body inside the boxes.
fn record(status: TrackStatus, end: (f64, f64, f64)) -> Record {
    Record {
        states: vec![state(0.0, 0.5, 0.6, 0.0), state(20.0, end.0, end.1, end.2)],
        steering: vec![
            steering(1.0, TrackStatus::Tracking, 0.02),
            steering(20.0, status, 0.5),
        ],
        mocap: vec![
            // Before tracking: not counted, even though it touches a wall.
            mocap(0.5, &[[0.0, 0.6], [0.1, 0.6]]),
            mocap(2.0, &[[1.0, 0.6], [1.1, 0.62]]),
            mocap(10.0, &[[2.0, 0.55], [2.1, 0.6]]),
        ],
        path: Some(path()),
        tracking_from: Some(1.0),
        done_at: Some(20.0),
        status: Some(status),
        ..Record::default()
    }
}

fn quiet() -> RunOutcome {
    RunOutcome {
        restarts: 0,
        safe_state: None,
    }
}

#[test]
fn a_run_that_ends_at_the_goal_is_reached_with_its_boxes_recorded() {
    let rec = record(TrackStatus::Done, (3.3, 2.3, 1.0471975511965976));
    let asked = Asked {
        phi_rate_limit: Some(0.5),
        calibration: Some("cal.toml".into()),
    };
    let s = score(&fig10a(), &rec, &quiet(), &asked).unwrap();
    let sum = &s.summary;
    assert!(sum.reached, "{sum:?}");
    assert_eq!((sum.outcome, sum.failure.as_deref()), ("reached", None));
    assert_eq!(sum.tracker_status, "done");
    assert_eq!(
        s.tracked,
        vec![1, 2],
        "the frame before tracking is left out"
    );
    assert_eq!((sum.mocap_samples, sum.collision_samples), (2, 0));
    assert_eq!(sum.body_inside_boxes, 1.0);
    assert_eq!((sum.time_to_goal_s, sum.planned_time_s), (19.0, 20.0));
    assert_eq!(sum.max_cross_track_m, 0.02, "only while tracking");
    assert_eq!(
        (sum.box_left_m, sum.box_right_m),
        ([0.1, 0.1], [0.15, 0.15])
    );
    assert_eq!(sum.calibration.as_deref(), Some("cal.toml"));
    assert_eq!(s.boxes.len(), 4);
}

#[test]
fn a_miss_a_collision_and_an_excursion_are_said_in_that_order() {
    let mut rec = record(TrackStatus::Done, (3.0, 2.3, 1.0471975511965976));
    // Into the obstacle at (1.9, 0.8), 0.3 outside the boxes' left side.
    rec.mocap.push(mocap(12.0, &[[1.9, 0.8], [2.0, 0.8]]));
    let s = score(&fig10a(), &rec, &quiet(), &Asked::default()).unwrap();
    let sum = &s.summary;
    assert!(!sum.reached);
    assert_eq!(sum.outcome, "missed");
    assert_eq!(
        sum.failure.as_deref(),
        Some(
            "goal missed by 0.300 m (tolerance 0.100 m); collision: the body touched an \
             obstacle or a wall in 1 mocap samples"
        )
    );
    assert_eq!(s.outside.len(), 1);
    assert!(
        (sum.max_excursion_m - 0.1).abs() < 1e-9,
        "{}",
        sum.max_excursion_m
    );
    assert!((sum.body_inside_boxes - 2.0 / 3.0).abs() < 1e-12);
}

#[test]
fn a_timeout_a_safe_state_and_ctrl_c_pick_the_outcome() {
    let mut rec = record(TrackStatus::Tracking, (2.0, 0.6, 0.0));
    rec.done_at = None;
    rec.timed_out = Some("timed out after 90.0 s (sim) following the path".into());
    let s = score(&fig10a(), &rec, &quiet(), &Asked::default()).unwrap();
    assert_eq!(s.summary.outcome, "timed_out");
    assert!(
        s.summary
            .failure
            .as_deref()
            .unwrap()
            .starts_with("timed out after 90.0 s (sim) following the path ("),
        "{:?}",
        s.summary.failure
    );
    let safe = RunOutcome {
        restarts: 6,
        safe_state: Some(SafeState {
            role: "planner".into(),
            restarts: 6,
            within_s: 20.1,
            at_s: 31.0,
            message: "role planner given up".into(),
        }),
    };
    let s = score(&fig10a(), &rec, &safe, &Asked::default()).unwrap();
    assert_eq!(
        s.summary.outcome, "missed",
        "the safe state explains the timeout"
    );
    assert_eq!(
        s.summary.failure.as_deref(),
        Some("safe state: role planner given up")
    );
    assert_eq!(
        (s.summary.restarts, s.summary.safe_state_at_s),
        (6, Some(31.0))
    );
    rec.interrupted = true;
    let s = score(&fig10a(), &rec, &safe, &Asked::default()).unwrap();
    assert_eq!(s.summary.outcome, "interrupted");
}

#[test]
fn without_a_path_there_is_only_the_reason() {
    let sc = fig10a();
    let mut rec = Record {
        timed_out: Some("timed out after 60 s waiting for the roles".into()),
        ..Record::default()
    };
    let e = score(&sc, &rec, &quiet(), &Asked::default()).unwrap_err();
    assert_eq!(
        e,
        Ending::TimedOut("timed out after 60 s waiting for the roles".into())
    );
    rec.interrupted = true;
    let e = score(&sc, &rec, &quiet(), &Asked::default()).unwrap_err();
    assert!(matches!(e, Ending::Interrupted(_)), "{e:?}");
    let e = score(&sc, &Record::default(), &quiet(), &Asked::default()).unwrap_err();
    assert!(matches!(e, Ending::Error(_)), "{e:?}");
}

#[test]
fn the_goal_judgement_names_what_was_missed() {
    let sc = fig10a();
    let goal = sc.goal.unwrap();
    let at = |theta| state(1.0, 3.3, 2.3, theta);
    let j = judge_goal(TrackStatus::Done, Some(&at(1.0471975511965976)), &goal, &[]);
    assert!(j.reached && j.reason.is_none());
    let j = judge_goal(TrackStatus::Done, Some(&at(1.5)), &goal, &[]);
    assert!(!j.reached);
    assert!(
        j.reason
            .unwrap()
            .starts_with("goal heading missed by 0.453 rad"),
        "heading"
    );
    let worst = [steering(1.0, TrackStatus::Failed, 0.4)];
    let j = judge_goal(TrackStatus::Failed, Some(&at(1.0)), &goal, &worst);
    assert!(j.reason.unwrap().contains("cross-track error 0.400 m"));
    let j = judge_goal(TrackStatus::Idle, None, &goal, &[]);
    assert_eq!(
        j.reason.unwrap(),
        "the tracker did not finish (status Idle)"
    );
    assert!(j.position_error_m.is_nan());
}

#[test]
fn the_summary_table_names_the_calibration_and_the_reason() {
    let sc = fig10a();
    let mut rec = record(TrackStatus::Done, (3.0, 2.3, 1.0471975511965976));
    rec.mocap.truncate(2);
    let asked = Asked {
        phi_rate_limit: None,
        calibration: Some("cal.toml".into()),
    };
    let s = score(&sc, &rec, &quiet(), &asked).unwrap();
    let text = super::report::summary_table(&s.summary, &sc.goal.unwrap());
    assert!(
        text.starts_with("\nreached the goal                   NO\n"),
        "{text}"
    );
    assert!(
        text.contains(
            "box sides                          left 0.100–0.100 m, right 0.150–0.150 m \
             (calibration cal.toml)\n"
        ),
        "{text}"
    );
    assert!(
        text.ends_with(
            "why not                            goal missed by 0.300 m (tolerance 0.100 m)\n"
        ),
        "{text}"
    );
}
