use super::*;
use crate::planner_by_name;
use proptest::prelude::*;
use srs_msgs::PathStatus;

const DEPLOY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/scenarios");

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!("{DEPLOY}/{name}.toml")).expect("scenario file")
}

const LIMIT: Duration = Duration::from_secs(5);

#[test]
fn scenario_request_problem_plan_path_round_trip() {
    for name in ["fig10a", "fig10b", "fig9"] {
        let s = scenario(name);
        let req = request_from_scenario(&s, 42).unwrap();
        let direct = Problem::from_scenario(&s).unwrap();
        let via = problem_from_request(&req).unwrap();
        assert_eq!(via.world.arena, direct.world.arena, "{name}");
        assert_eq!(via.world.circles, direct.world.circles, "{name}");
        assert_eq!(via.start, direct.start, "{name}");
        assert_eq!(via.goal, direct.goal, "{name}");
        assert_eq!(via.position_tolerance, direct.position_tolerance);
        assert_eq!(via.heading_tolerance, direct.heading_tolerance);
        assert_eq!(via.robot, direct.robot, "{name}");

        let plan = planner_by_name("astar").unwrap().plan(&via).unwrap();
        let path = path_from_plan(42, PlannerKind::Astar, &plan, 0.001).unwrap();
        assert_eq!(path.status(), PathStatus::Ok);
        assert_eq!(path.request_id, 42);
        assert_eq!(path.planner, PlannerKind::Astar as u8);
        assert_eq!(path.nodes().len(), plan.poses.len());
        assert_eq!(path.length, plan.length);
        for (i, (n, q)) in path.nodes().iter().zip(&plan.poses).enumerate() {
            assert_eq!((n.pose.x, n.pose.y, n.pose.theta), (q.x, q.y, q.theta));
            assert_eq!(n.t, plan.times[i]);
            match plan.segments.get(i) {
                Some(seg) => assert_eq!(
                    (n.alpha, n.w_left, n.w_right),
                    (seg.alpha, seg.w_left, seg.w_right)
                ),
                None => assert_eq!((n.alpha, n.w_left, n.w_right), (0.0, 0.0, 0.0)),
            }
        }

        // The service's answer is the same path, ending within tolerance of the goal.
        let served = serve(&req, LIMIT);
        assert_eq!(
            served.status(),
            PathStatus::Ok,
            "{}",
            served.reason.as_str()
        );
        let end = served.nodes().last().unwrap().pose;
        let goal = req.goal;
        assert!((end.x - goal.x).hypot(end.y - goal.y) <= req.position_tolerance + 1e-9);
        assert!(crate::wrap_angle(end.theta - goal.theta).abs() <= req.heading_tolerance + 1e-9);
        assert_eq!(served.nodes(), path.nodes());
    }
}

#[test]
fn paper_planner_is_served_by_kind() {
    let mut req = request_from_scenario(&scenario("fig10a"), 7).unwrap();
    req.set_planner(PlannerKind::Paper);
    let p = serve(&req, LIMIT);
    assert_eq!(p.planner, PlannerKind::Paper as u8);
    assert_eq!(p.request_id, 7);
    // paper may or may not solve it; either way it answers, with a reason on failure.
    match p.status() {
        PathStatus::Ok => assert!(p.n_nodes >= 2),
        PathStatus::Failed => assert!(!p.reason.as_str().is_empty()),
        PathStatus::None => panic!("no status"),
    }
}

#[test]
fn calibrated_robot_survives_the_message() {
    let text = std::fs::read_to_string(format!("{DEPLOY}/fig10a.toml")).unwrap();
    let table = r#"
[[robot.calibration]]
offset = -0.3
speed = 0.1471
left = 0.09
right = 0.055
radius = -0.6727
[[robot.calibration]]
offset = 0.0
speed = 0.1345
left = 0.1
right = 0.1
radius = inf
[[robot.calibration]]
offset = 0.3
speed = 0.1216
left = 0.06
right = 0.09
radius = 0.7856
"#;
    // Only [robot] has these keys: drop them so the table gives speed, alpha_max and the box.
    let text: String = text
        .lines()
        .filter(|l| {
            !["speed", "alpha_max", "box_width", "box_max_shift"]
                .iter()
                .any(|k| l.starts_with(&format!("{k} ")))
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let text = text.replacen("[[obstacle]]", &format!("{table}[[obstacle]]"), 1);
    let s = Scenario::from_toml_str(&text).unwrap();
    let robot = s.robot.clone().unwrap();
    assert!(matches!(robot.box_model, BoxModel::Table(_)));
    let req = request_from_scenario(&s, 1).unwrap();
    assert_eq!(req.robot.n_calibration, 3);
    assert_eq!(robot_from_spec(&req.robot).unwrap(), robot);
    // The derived fields may also be left at 0 in the message: the same table resolves them.
    let mut spec = req.robot;
    spec.speed = 0.0;
    spec.alpha_max = 0.0;
    assert_eq!(robot_from_spec(&spec).unwrap(), robot);
    // A box model and a table at once is refused, naming the field.
    spec.box_width = 0.2;
    let e = robot_from_spec(&spec).unwrap_err().to_string();
    assert!(e.contains("robot.calibration"), "{e}");
}

fn failed_reason(p: &Path) -> String {
    assert_eq!(p.status(), PathStatus::Failed);
    assert_eq!(p.n_nodes, 0);
    p.reason.as_str().to_owned()
}

#[test]
fn a_failed_plan_is_a_failed_path_with_the_reason() {
    let mut req = request_from_scenario(&scenario("fig10a"), 9).unwrap();
    let o = req.world.obstacles()[0];
    req.goal = m::Pose::new(o.x, o.y, 0.0);
    let p = serve(&req, LIMIT);
    assert_eq!(p.request_id, 9);
    let r = failed_reason(&p);
    assert!(r.starts_with("goal_in_collision:"), "{r}");

    let err = PlanError::Timeout {
        expansions: 10,
        elapsed_ms: 1.0,
    };
    let p = failed_path(3, Some(PlannerKind::Paper), &err, 0.5);
    assert_eq!(p.request_id, 3);
    assert_eq!(p.planner, PlannerKind::Paper as u8);
    assert_eq!(p.plan_time, 0.5);
    assert!(failed_reason(&p).starts_with("timeout: timed out after 10"));
}

/// One way to break a request.
type Mutate = Box<dyn Fn(&mut PlanRequest)>;

#[test]
fn bad_values_name_the_field() {
    let base = request_from_scenario(&scenario("fig10a"), 5).unwrap();
    let cases: Vec<(&str, Mutate)> = vec![
        ("planner", Box::new(|r| r.planner = 9)),
        ("start", Box::new(|r| r.start.x = f64::NAN)),
        ("goal", Box::new(|r| r.goal.theta = f64::INFINITY)),
        (
            "position_tolerance",
            Box::new(|r| r.position_tolerance = 0.0),
        ),
        (
            "heading_tolerance",
            Box::new(|r| r.heading_tolerance = -1.0),
        ),
        ("time_limit", Box::new(|r| r.time_limit = -1.0)),
        (
            "world.arena_min",
            Box::new(|r| r.world.arena_min = [5.0, 0.0]),
        ),
        (
            "world.arena_max",
            Box::new(|r| r.world.arena_max = [f64::NAN, 0.0]),
        ),
        ("world.n_obstacles", Box::new(|r| r.world.n_obstacles = 65)),
        (
            "world.obstacles[1].r",
            Box::new(|r| r.world.obstacles[1].r = 0.0),
        ),
        (
            "world.obstacles[0]",
            Box::new(|r| r.world.obstacles[0].x = f64::NAN),
        ),
        ("robot.primitives", Box::new(|r| r.robot.primitives = 20)),
        ("robot.step", Box::new(|r| r.robot.step = 0.0)),
        ("robot.speed", Box::new(|r| r.robot.speed = f64::NAN)),
        ("robot.alpha_max", Box::new(|r| r.robot.alpha_max = 4.0)),
        ("robot.box_width", Box::new(|r| r.robot.box_width = 0.0)),
        (
            "robot.n_calibration",
            Box::new(|r| r.robot.n_calibration = 17),
        ),
    ];
    for (field, f) in cases {
        let mut req = base;
        f(&mut req);
        let r = failed_reason(&serve(&req, LIMIT));
        assert!(r.starts_with("invalid: "), "{field}: {r}");
        assert!(r.contains(field), "{field}: {r}");
    }
}

#[test]
fn too_many_nodes_is_an_error_not_a_truncation() {
    let s = scenario("fig10a");
    let problem = Problem::from_scenario(&s).unwrap();
    let mut plan = planner_by_name("astar").unwrap().plan(&problem).unwrap();
    let (p, t, seg) = (plan.poses[0], plan.times[0], plan.segments[0]);
    while plan.poses.len() <= srs_msgs::MAX_PATH_NODES {
        plan.poses.push(p);
        plan.times.push(t);
        plan.segments.push(seg);
    }
    let e = path_from_plan(1, PlannerKind::Astar, &plan, 0.0).unwrap_err();
    assert_eq!(e.reason(), "too_many_nodes");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]
    /// Whatever a foreign process puts in the numbers, the answer is a path with the request's id:
    /// Ok and within tolerance, or Failed with a reason. Never a panic.
    #[test]
    fn any_request_gets_an_answer(
        vals in prop::collection::vec(prop_oneof![
            4 => -5.0f64..5.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(0.0),
        ], 10),
        n_obs in 0u16..80,
        n_cal in 0u16..20,
        prims in 0u16..40,
        planner in 0u8..3,
    ) {
        let mut req = request_from_scenario(&scenario("fig10a"), 77).unwrap();
        req.start = m::Pose::new(vals[0], vals[1], vals[2]);
        req.goal = m::Pose::new(vals[3], vals[4], vals[5]);
        req.world.arena_min = [vals[6], vals[7]];
        req.robot.speed = vals[8];
        req.robot.box_width = vals[9];
        req.world.n_obstacles = n_obs;
        req.robot.n_calibration = n_cal;
        req.robot.primitives = prims;
        req.planner = planner;
        req.time_limit = 0.05;
        let p = serve(&req, Duration::from_millis(50));
        prop_assert_eq!(p.request_id, 77);
        match p.status() {
            PathStatus::Ok => {
                let end = p.nodes().last().unwrap().pose;
                prop_assert!((end.x - req.goal.x).hypot(end.y - req.goal.y) <= req.position_tolerance + 1e-9);
            }
            PathStatus::Failed => prop_assert!(!p.reason.as_str().is_empty()),
            PathStatus::None => prop_assert!(false, "no status"),
        }
    }
}
