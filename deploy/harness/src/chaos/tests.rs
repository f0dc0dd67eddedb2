use super::*;
use crate::navigate::{Producers, Summary};
use srs_supervisor::{Pipeline, Supervision};

fn producers() -> Producers {
    let p =
        Pipeline::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../pipelines/navigate.toml").as_ref())
            .unwrap();
    Producers::of_pipeline(&p).unwrap()
}

fn cfg(rounds: u32, interval: f64) -> ChaosConfig {
    ChaosConfig::new(interval, rounds, "planner", &producers())
}

#[test]
fn the_victims_are_the_producers_the_link_last() {
    assert_eq!(
        cfg(1, 1.0).victims,
        ["controller", "tracker", "sensing", "planner", "link"]
    );
    let p = producers();
    assert_eq!(p.producer_of("mocap"), Some("link"));
    assert_eq!(
        p.output_of("planner"),
        None,
        "the path only comes on request"
    );
    assert_eq!(p.output_of("controller"), Some("command"));
}

#[test]
fn a_plan_that_cannot_fit_is_refused_with_what_would() {
    let sup = Supervision::default();
    // 6 rounds: 30 SIGKILLs + 1 SIGSTOP every 0.5 s ≈ 0.5 + 29 × 0.5 + 2.5 + 0.5 = 18 s.
    let plan = cfg(6, 0.5).plan();
    assert_eq!(plan.len(), 31);
    let need = needed_s(&plan, 0.5, sup.heartbeat_timeout_s);
    assert!((need - 18.0).abs() < 1e-9, "{need}");
    assert!(check_fits(&cfg(6, 0.5), 1.0, 29.1, &sup).is_ok());
    // The case: 10 rounds at 4× on a 29 s path.
    assert_eq!(cfg(10, 1.0).plan().len(), 51);
    let e = check_fits(&cfg(10, 1.0), 4.0, 29.1, &sup).unwrap_err();
    assert!(
        e.contains("51 faults")
            && e.contains("need about 53.0 s")
            && e.contains("7.3 s at --speed 4"),
        "{e}"
    );
    // Not even one round fits at 4× (5 faults + the SIGSTOP ≈ 9 s): only a slower run.
    assert!(
        !e.contains("--rounds") && !e.contains("--interval 0.5"),
        "{e}"
    );
    // The suggested speed fits.
    let speed: f64 = e
        .split("Use --speed ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect("a suggested speed");
    assert!(check_fits(&cfg(10, 1.0), speed, 29.1, &sup).is_ok());
    // At 2× (14.6 s): fewer rounds would do; for 2 rounds every 3 s, a shorter interval.
    let e = check_fits(&cfg(10, 1.0), 2.0, 29.1, &sup).unwrap_err();
    assert!(e.ends_with("or --rounds 2"), "{e}");
    let e = check_fits(&cfg(2, 3.0), 2.0, 29.1, &sup).unwrap_err();
    assert!(e.ends_with("or --interval 0.5"), "{e}");
}

#[test]
fn chaos_raises_the_intensity_limit_only_when_its_plan_needs_it() {
    let sup = Supervision::default();
    let (s, note) = supervision_for(&cfg(1, 1.0).plan(), &sup);
    assert_eq!(s, sup, "{note}");
    let (s, note) = supervision_for(&cfg(6, 1.0).plan(), &sup);
    assert_eq!(s.max_restarts, 9, "planner: 6 kills + 1 stop + 2");
    assert!(note.contains("max_restarts = 9 within 30 s"), "{note}");
}

pub(crate) fn summary() -> Summary {
    Summary {
        scenario: "fig10a".into(),
        reached: true,
        tracker_status: "done".into(),
        final_position_error_m: 0.05,
        final_heading_error_rad: 0.01,
        time_to_goal_s: 30.0,
        planned_time_s: 29.1,
        path_length_m: 3.5,
        max_cross_track_m: 0.1,
        body_inside_boxes: 1.0,
        max_excursion_m: 0.0,
        collision_samples: 0,
        mocap_samples: 3000,
        phi_rate_limit: None,
        calibration: None,
        box_left_m: [0.2, 0.2],
        box_right_m: [0.2, 0.2],
        outcome: "reached",
        failure: None,
        safe_state: None,
        safe_state_at_s: None,
        restarts: 0,
        topics: Vec::new(),
    }
}

#[test]
fn the_verdict_says_why() {
    let mut summary = summary();
    let mut monkey = Monkey::new(&cfg(1, 0.5), producers());
    monkey.next = monkey.plan.len();
    assert!(verdict(&summary, &monkey, true).is_empty(), "all well");
    let v = verdict(&summary, &monkey, false);
    assert_eq!(v.len(), 1);
    assert!(v[0].contains("more or fewer publishers"), "{v:?}");
    monkey.next = 2;
    let v = verdict(&summary, &monkey, true);
    assert_eq!(v.len(), 1);
    assert!(v[0].contains("planned faults sent"), "{v:?}");
    summary.reached = false;
    summary.tracker_status = "failed".into();
    summary.safe_state =
        Some("role planner given up after 6 restarts in 20.1 s (limit 5 within 30 s)".into());
    summary.safe_state_at_s = Some(31.0);
    let v = verdict(&summary, &monkey, true);
    assert_eq!(
        v[0],
        "safe state: role planner given up after 6 restarts in 20.1 s (limit 5 within 30 s) (at 31.0 s)"
    );
    assert_eq!(v.len(), 3, "{v:?}");
    assert!(v[1].starts_with("the goal was missed"), "{v:?}");
    assert!(
        v[2].contains("0 of 6 planned faults sent, 0 healed"),
        "{v:?}"
    );
}

#[test]
fn every_streaming_topic_is_accounted_against_its_producer() {
    let mut summary = summary();
    let stats = |topic, publishers| crate::navigate::TopicStats {
        topic,
        received: 10,
        lost: 0,
        duplicated: 0,
        out_of_order: 0,
        publishers,
    };
    summary.topics = vec![stats("mocap", 1), stats("command", 2), stats("path", 1)];
    let monkey = Monkey::new(&cfg(1, 0.5), producers());
    let a = account(&summary, &producers(), &monkey);
    assert_eq!(a.len(), 2, "the path is not accounted");
    assert!(a[0].explained && a[0].producer == "link");
    assert!(!a[1].explained, "a second publisher without a fault");
}

#[test]
fn restart_times_by_nearest_rank() {
    let v: Vec<f64> = (1..=100).map(f64::from).collect();
    let r = RestartTimes::of(&v).unwrap();
    assert_eq!((r.p50_ms, r.p99_ms, r.max_ms), (50.0, 99.0, 100.0));
    let r = RestartTimes::of(&[7.0]).unwrap();
    assert_eq!((r.p50_ms, r.p99_ms), (7.0, 7.0));
    assert!(RestartTimes::of(&[]).is_none());
}

#[test]
fn the_tables_show_every_fault_and_mark_an_unexplained_gap() {
    let monkey = Monkey::new(&cfg(1, 0.5), producers());
    let text = report::faults_table(&monkey);
    assert!(text.contains("ROLE        SIGNAL    OLD PID"), "{text}");
    assert!(
        text.ends_with("longest gap between gait commands: 0 ms\n"),
        "{text}"
    );
    let mut summary = summary();
    let stats = |topic, publishers| crate::navigate::TopicStats {
        topic,
        received: 10,
        lost: 1,
        duplicated: 0,
        out_of_order: 0,
        publishers,
    };
    summary.topics = vec![stats("mocap", 1), stats("state", 2)];
    let text = report::accounts_table(&account(&summary, &producers(), &monkey));
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert!(!lines[1].contains("unexplained") && lines[2].ends_with("  ← unexplained"));
    let json = report::json(&summary, &monkey, &Supervision::default(), false, &[], 1);
    assert_eq!(json["exit_code"], 1);
    assert_eq!(json["planned_faults"], 6);
    assert_eq!(json["seq_gaps_accounted"], false);
}
