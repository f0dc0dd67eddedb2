use super::*;
use proptest::prelude::*;

const DEPLOY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/scenarios");

fn deploy(name: &str) -> String {
    std::fs::read_to_string(format!("{DEPLOY}/{name}.toml")).expect("scenario file")
}

const BASE: &str = r#"
name = "t"
[arena]
min = [0.0, 0.0]
max = [4.0, 3.0]
[start]
pose = [0.5, 0.6, 0.0]
[goal]
pose = [3.3, 2.3, 1.0]
position_tolerance = 0.1
heading_tolerance = 0.17
[robot]
speed = 0.12
step = 1.0
alpha_max = 0.157
primitives = 21
box_width = 0.25
box_max_shift = 0.05
[[obstacle]]
center = [1.9, 0.8]
diameter = 0.3
"#;

fn err_of(text: &str) -> String {
    Scenario::from_toml_str(text)
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn all_deploy_scenarios_load() {
    for name in ["fig7", "fig9", "fig10a", "fig10b", "ilc-straight"] {
        let s = Scenario::load(format!("{DEPLOY}/{name}.toml"))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(s.name, name);
    }
}

#[test]
fn deploy_copies_match_shared() {
    for name in ["fig7", "fig9", "fig10a", "fig10b", "ilc-straight"] {
        let shared = format!("/work/shared/scenarios/{name}.toml");
        if let Ok(orig) = std::fs::read_to_string(&shared) {
            assert_eq!(orig, deploy(name), "{name} differs from {shared}");
        }
    }
}

#[test]
fn fig7_fields_are_typed() {
    let s = Scenario::from_toml_str(&deploy("fig7")).unwrap();
    let r = s.robot.as_ref().unwrap();
    assert_eq!(r.primitives, 21);
    assert!((r.min_turning_radius() - 0.2 / (std::f64::consts::PI / 3.0)).abs() < 1e-12);
    let Some(Obstacles::Grid(g)) = &s.obstacles else {
        panic!("grid")
    };
    assert_eq!(g.slots().len(), 18);
    let st = s.study.unwrap();
    assert_eq!(st.counts, (1, 18));
    assert_eq!(st.trials_per_count, 100);
    assert_eq!(st.seed, 7);
    let p = s.planning().unwrap();
    assert_eq!(p.goal.position_tolerance, 0.05);
}

#[test]
fn ilc_sections_are_typed() {
    let s = Scenario::from_toml_str(&deploy("ilc-straight")).unwrap();
    assert_eq!(s.duration, Some(20.0));
    assert_eq!(s.seed, Some(4));
    let g = s.gait.unwrap();
    assert_eq!(g.frequency, 1.0);
    assert_eq!(g.supply_psi, Some(19.0));
    assert_eq!(s.ilc.unwrap().gain, 0.3);
    assert_eq!(s.variation.unwrap().flow_rate, 0.15);
    let sw = s.sweep.clone().unwrap();
    assert_eq!(sw.frequencies.len(), 10);
    assert_eq!(sw.repeats, 5);
    assert!(s.planning().is_err());
}

#[test]
fn alphas_are_symmetric_and_centred() {
    let s = Scenario::from_toml_str(BASE).unwrap();
    let a = s.robot.unwrap().alphas();
    assert_eq!(a.len(), 21);
    assert_eq!(a[10], 0.0);
    for i in 0..21 {
        assert!((a[i] + a[20 - i]).abs() < 1e-15);
    }
    assert!((a[20] - 0.157).abs() < 1e-15);
}

#[test]
fn linear_box_shifts_outward() {
    let s = Scenario::from_toml_str(BASE).unwrap();
    let r = s.robot.unwrap();
    assert_eq!(r.box_sides(0.0), (0.125, 0.125));
    let (l, rr) = r.box_sides(r.alpha_max);
    assert!((l - 0.075).abs() < 1e-12 && (rr - 0.175).abs() < 1e-12);
    let (l2, r2) = r.box_sides(-r.alpha_max);
    assert!((l2 - rr).abs() < 1e-12 && (r2 - l).abs() < 1e-12);
}

fn replace(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "{from}");
    BASE.replacen(from, to, 1)
}

#[test]
fn bad_values_name_their_field() {
    let cases: Vec<(String, &str)> = vec![
        (
            replace("primitives = 21", "primitives = 20"),
            "robot.primitives: must be odd and >= 1, got 20",
        ),
        (
            replace("primitives = 21", "primitives = 0"),
            "robot.primitives: must be odd and >= 1, got 0",
        ),
        (
            replace("primitives = 21", "primitives = -3"),
            "robot.primitives",
        ),
        (
            replace("alpha_max = 0.157", "alpha_max = 0.0"),
            "robot.alpha_max: must be > 0",
        ),
        (
            replace("alpha_max = 0.157", "alpha_max = -0.1"),
            "robot.alpha_max",
        ),
        (
            replace("alpha_max = 0.157", "alpha_max = nan"),
            "robot.alpha_max: must be finite",
        ),
        (
            replace("speed = 0.12", "speed = inf"),
            "robot.speed: must be finite",
        ),
        (
            replace("pose = [0.5, 0.6, 0.0]", "pose = [0.5, nan, 0.0]"),
            "start.pose[1]: must be finite",
        ),
        (
            replace("diameter = 0.3", "diameter = -0.3"),
            "obstacle[0].diameter: must be > 0",
        ),
        (
            replace("diameter = 0.3", "diameter = 0.0"),
            "obstacle[0].diameter",
        ),
        (
            replace("pose = [0.5, 0.6, 0.0]", "pose = [5.0, 0.6, 0.0]"),
            "start.pose: (5, 0.6) is outside the arena",
        ),
        (
            replace("pose = [3.3, 2.3, 1.0]", "pose = [3.3, -2.3, 1.0]"),
            "goal.pose",
        ),
        (
            replace("center = [1.9, 0.8]", "center = [0.6, 0.6]"),
            "start.pose: (0.5, 0.6) is inside obstacle[0]",
        ),
        (
            replace("center = [1.9, 0.8]", "center = [3.3, 2.2]"),
            "goal.pose: (3.3, 2.3) is inside obstacle[0]",
        ),
        (
            replace("max = [4.0, 3.0]", "max = [4.0, 0.0]"),
            "arena.min: must be < arena.max",
        ),
        (
            replace("max = [4.0, 3.0]", "max = [inf, 3.0]"),
            "arena.max[0]: must be finite",
        ),
        (
            replace("position_tolerance = 0.1", "position_tolerance = 0.0"),
            "goal.position_tolerance: must be > 0",
        ),
        (
            replace("heading_tolerance = 0.17", "heading_tolerance = -1.0"),
            "goal.heading_tolerance: must be > 0",
        ),
        (
            replace("step = 1.0", "step = 1.0\nwheels = 4"),
            "unknown field `wheels`",
        ),
        (
            replace("name = \"t\"", "name = \"t\"\ncolour = 1"),
            "unknown field `colour`",
        ),
        (
            replace("box_max_shift = 0.05", "box_max_shift = 0.2"),
            "robot.box_max_shift",
        ),
        (
            replace("box_width = 0.25", "box_width = 2.0"),
            "robot.box_width: inner box side",
        ),
        (
            replace("step = 1.0", "step = 0.0"),
            "robot.step: must be > 0",
        ),
    ];
    for (text, want) in cases {
        let e = err_of(&text);
        assert!(e.contains(want), "wanted `{want}` in `{e}`");
    }
}

#[test]
fn too_many_obstacles_is_an_error() {
    let mut text = BASE.to_string();
    for i in 0..MAX_OBSTACLES {
        text.push_str(&format!(
            "[[obstacle]]\ncenter = [{}, 2.9]\ndiameter = 0.01\n",
            0.05 * i as f64 + 0.01
        ));
    }
    let e = err_of(&text);
    assert!(e.contains("obstacle: at most 64 obstacles, got 65"), "{e}");
}

#[test]
fn list_and_grid_together_is_an_error() {
    let text = format!("{BASE}[obstacles]\ndiameter = 0.2\ngrid_x = [1.0]\ngrid_y = [1.0]\n");
    assert!(err_of(&text).starts_with("obstacles:"));
}

#[test]
fn study_bounds_are_checked() {
    let fig7 = deploy("fig7");
    let e = err_of(&fig7.replace("counts = [1, 18]", "counts = [1, 19]"));
    assert!(e.contains("study.counts[1]"), "{e}");
    let e = err_of(&fig7.replace("counts = [1, 18]", "counts = [5, 2]"));
    assert!(e.contains("study.counts"), "{e}");
    let e = err_of(&fig7.replace("time_limit = 1.0", "time_limit = 0.0"));
    assert!(e.contains("study.time_limit"), "{e}");
}

const TABLE3: &str = r#"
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
radius = 4.467
[[robot.calibration]]
offset = 0.3
speed = 0.1216
left = 0.06
right = 0.09
radius = 0.7856
"#;

fn calibrated() -> String {
    let base = BASE
        .replace("speed = 0.12\n", "")
        .replace("alpha_max = 0.157\n", "")
        .replace("box_width = 0.25\n", "")
        .replace("box_max_shift = 0.05\n", "");
    // The table must sit inside [robot], before the obstacles.
    base.replacen("[[obstacle]]", &format!("{TABLE3}[[obstacle]]"), 1)
}

#[test]
fn calibration_table_resolves() {
    let s = Scenario::from_toml_str(&calibrated()).unwrap();
    let r = s.robot.unwrap();
    assert_eq!(r.calibration.len(), 3);
    assert!((r.speed - 0.1216).abs() < 1e-12);
    let a_pos: f64 = 0.1216 / 0.7856;
    let a_neg = 0.1471 / 0.6727;
    assert!((r.alpha_max - a_pos.min(a_neg)).abs() < 1e-12);
    // At a row's alpha the table is reproduced; in between it is linear.
    let (l, rr) = r.box_sides(0.1345 / 4.467);
    assert!((l - 0.1).abs() < 1e-12 && (rr - 0.1).abs() < 1e-12);
    let (l, rr) = r.box_sides(a_pos);
    assert!((l - 0.06).abs() < 1e-12 && (rr - 0.09).abs() < 1e-12);
    let (l, _) = r.box_sides(-10.0);
    assert_eq!(l, 0.09);
}

#[test]
fn calibration_rows_are_checked() {
    let e = err_of(&calibrated().replace("left = 0.06", "left = -0.06"));
    assert!(e.starts_with("robot.calibration[2].left"), "{e}");
    let e = err_of(&calibrated().replace("radius = 4.467", "radius = 0.0"));
    assert!(e.starts_with("robot.calibration[1].radius"), "{e}");
    let e = err_of(&calibrated().replace("offset = 0.0", "offset = 0.5"));
    assert!(e.starts_with("robot.calibration[2].offset"), "{e}");
    let e = err_of(&calibrated().replace("speed = 0.1345", "speed = nan"));
    assert!(e.starts_with("robot.calibration[1].speed"), "{e}");
}

fn grid() -> ObstacleGrid {
    let s = Scenario::from_toml_str(&deploy("fig7")).unwrap();
    match s.obstacles {
        Some(Obstacles::Grid(g)) => g,
        _ => unreachable!(),
    }
}

#[test]
fn fig7_fields_are_deterministic_and_distinct() {
    let g = grid();
    let s = Scenario::from_toml_str(&deploy("fig7")).unwrap();
    let all = fig7_fields(&s).unwrap();
    assert_eq!(all.len(), 1800);
    assert_eq!(all, fig7_fields(&s).unwrap());
    assert_eq!(all[0], fig7_field(&g, 7, 1, 0).unwrap());
    assert_eq!(all[1799], fig7_field(&g, 7, 18, 99).unwrap());
    assert_eq!(all[1799].centers, g.slots());
    assert_ne!(
        fig7_field(&g, 7, 9, 0).unwrap(),
        fig7_field(&g, 7, 9, 1).unwrap()
    );
    assert_ne!(
        fig7_field(&g, 7, 9, 0).unwrap(),
        fig7_field(&g, 8, 9, 0).unwrap()
    );
    assert!(fig7_field(&g, 7, 19, 0).is_err());
}

#[test]
fn fig7_slot_choice_is_roughly_uniform() {
    let g = grid();
    let mut hits = [0usize; 18];
    let trials = 3000;
    for t in 0..trials {
        for c in fig7_field(&g, 1, 3, t).unwrap().centers {
            hits[g.slots().iter().position(|s| *s == c).unwrap()] += 1;
        }
    }
    let expected = (trials * 3) as f64 / 18.0;
    for h in hits {
        assert!((h as f64 - expected).abs() < 0.15 * expected, "{hits:?}");
    }
}

#[test]
fn json_fields_round_trip_and_validate() {
    let g = grid();
    let fields: Vec<_> = (1..=3).map(|k| fig7_field(&g, 7, k, 0).unwrap()).collect();
    let text = fields_to_json(&fields);
    assert_eq!(fields_from_json(&text).unwrap(), fields);
    let e = fields_from_json(r#"{"instances":[{"count":2,"centers":[[0.0,1.0]]}]}"#).unwrap_err();
    assert!(e.to_string().starts_with("instances[0].count"), "{e}");
    assert!(
        fields_from_json(r#"{"instances":[{"count":1,"centers":[[0.0,1.0]],"x":1}]}"#).is_err()
    );
    assert!(fields_from_json("not json").is_err());
}

proptest! {
    #[test]
    fn field_has_k_distinct_grid_slots(seed in any::<u64>(), k in 0usize..=18, trial in 0usize..1000) {
        let g = grid();
        let f = fig7_field(&g, seed, k, trial).unwrap();
        prop_assert_eq!(f.centers.len(), k);
        let slots = g.slots();
        let mut idx: Vec<_> = f.centers.iter().map(|c| slots.iter().position(|s| s == c).unwrap()).collect();
        let n = idx.len();
        idx.dedup();
        prop_assert_eq!(idx.len(), n);
    }

    #[test]
    fn random_text_never_panics(s in "\\PC{0,200}") {
        let _ = Scenario::from_toml_str(&s);
        let _ = fields_from_json(&s);
    }

    #[test]
    fn arbitrary_numbers_are_validated_not_panicking(
        v in prop::num::f64::ANY, n in any::<i64>(), w in prop::num::f64::ANY
    ) {
        let text = BASE
            .replace("speed = 0.12", &format!("speed = {}", toml_f(v)))
            .replace("primitives = 21", &format!("primitives = {n}"))
            .replace("box_width = 0.25", &format!("box_width = {}", toml_f(w)));
        if let Ok(s) = Scenario::from_toml_str(&text) {
            let r = s.robot.unwrap();
            prop_assert!(r.speed.is_finite() && r.speed > 0.0);
            prop_assert!(r.primitives % 2 == 1);
        }
    }
}

fn toml_f(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:?}")
    }
}

#[test]
fn robot_params_round_trip() {
    for text in [BASE.to_string(), calibrated()] {
        let r = Scenario::from_toml_str(&text).unwrap().robot.unwrap();
        assert_eq!(Robot::from_params(&r.params()).unwrap(), r);
    }
}

#[test]
fn calibration_accepts_an_infinite_radius_as_straight() {
    let s =
        Scenario::from_toml_str(&calibrated().replace("radius = 4.467", "radius = inf")).unwrap();
    let r = s.robot.unwrap();
    let (l, rr) = r.box_sides(0.0);
    assert!((l - 0.1).abs() < 1e-12 && (rr - 0.1).abs() < 1e-12);
    let e = err_of(&calibrated().replace("radius = 4.467", "radius = nan"));
    assert!(e.starts_with("robot.calibration[1].radius"), "{e}");
}

#[test]
fn calibration_capacity_is_checked() {
    let mut p = Scenario::from_toml_str(&calibrated())
        .unwrap()
        .robot
        .unwrap()
        .params();
    let row = p.calibration[0];
    p.calibration = (0..=MAX_CALIBRATION_ROWS)
        .map(|i| CalibrationRow {
            offset: i as f64,
            ..row
        })
        .collect();
    let e = Robot::from_params(&p).unwrap_err().to_string();
    assert!(e.starts_with("robot.calibration:"), "{e}");
}

#[test]
fn a_2_mib_scenario_is_refused_before_parsing() {
    let dir = std::env::temp_dir().join(format!("srs-scenario-big-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("big.toml");
    // The attack of the issue: valid TOML, thousands of obstacles (parsed, this is ~100× the
    // file in memory before the obstacle count is refused).
    let mut text = String::from(BASE);
    let table = "[[obstacle]]\ncenter = [1.0, 1.0]\ndiameter = 0.1\n";
    while text.len() < 2 << 20 {
        text.push_str(table);
    }
    text.truncate(2 << 20);
    std::fs::write(&p, &text).unwrap();
    let t0 = std::time::Instant::now();
    let e = Scenario::load(&p).unwrap_err();
    let took = t0.elapsed();
    assert!(matches!(e, ScenarioError::Read(_)), "parsed first: {e}");
    assert_eq!(
        e.to_string(),
        format!(
            "{} is 2 MiB; scenario files are limited to 1 MiB",
            p.display()
        )
    );
    // Not a timing assertion: printed for the record.
    eprintln!("refused in {took:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
