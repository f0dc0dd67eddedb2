use super::*;
use core::mem::{align_of, size_of};

/// A layout change changes the fingerprint (the type name's tail) by itself; pinned here so it is
/// never unnoticed: a change of layout must come with a bump of the base version too.
#[test]
fn layouts_are_pinned() {
    let cases: [(&str, usize, usize, &str); 12] = [
        (
            "Header",
            size_of::<Header>(),
            align_of::<Header>(),
            type_name_of::<Header>(),
        ),
        (
            "Telemetry",
            size_of::<Telemetry>(),
            align_of::<Telemetry>(),
            type_name_of::<Telemetry>(),
        ),
        (
            "MocapFrame",
            size_of::<MocapFrame>(),
            align_of::<MocapFrame>(),
            type_name_of::<MocapFrame>(),
        ),
        (
            "SnakeState",
            size_of::<SnakeState>(),
            align_of::<SnakeState>(),
            type_name_of::<SnakeState>(),
        ),
        (
            "World",
            size_of::<World>(),
            align_of::<World>(),
            type_name_of::<World>(),
        ),
        (
            "PlanRequest",
            size_of::<PlanRequest>(),
            align_of::<PlanRequest>(),
            type_name_of::<PlanRequest>(),
        ),
        (
            "Path",
            size_of::<Path>(),
            align_of::<Path>(),
            type_name_of::<Path>(),
        ),
        (
            "Steering",
            size_of::<Steering>(),
            align_of::<Steering>(),
            type_name_of::<Steering>(),
        ),
        (
            "GaitCommand",
            size_of::<GaitCommand>(),
            align_of::<GaitCommand>(),
            type_name_of::<GaitCommand>(),
        ),
        (
            "Heartbeat",
            size_of::<Heartbeat>(),
            align_of::<Heartbeat>(),
            type_name_of::<Heartbeat>(),
        ),
        (
            "ControlRequest",
            size_of::<ControlRequest>(),
            align_of::<ControlRequest>(),
            type_name_of::<ControlRequest>(),
        ),
        (
            "ControlResponse",
            size_of::<ControlResponse>(),
            align_of::<ControlResponse>(),
            type_name_of::<ControlResponse>(),
        ),
    ];
    let pinned: [(&str, usize, usize, &str); 12] = [
        ("Header", 32, 8, "srs::Header/v1-bb8b507f27f9a421"),
        ("Telemetry", 224, 8, "srs::Telemetry/v1-5d0a9f356bc347ba"),
        ("MocapFrame", 440, 8, "srs::MocapFrame/v1-969031436ad6fe77"),
        ("SnakeState", 272, 8, "srs::SnakeState/v1-f2dd947313f4bb02"),
        ("World", 1608, 8, "srs::World/v1-e3f486717c1c95c8"),
        (
            "PlanRequest",
            2384,
            8,
            "srs::PlanRequest/v1-8b23a28300f49b06",
        ),
        ("Path", 14520, 8, "srs::Path/v1-397ba7d40976fee9"),
        ("Steering", 64, 8, "srs::Steering/v1-af0a2eeb989b334d"),
        (
            "GaitCommand",
            320,
            8,
            "srs::GaitCommand/v1-257cabb4257e8c15",
        ),
        ("Heartbeat", 264, 8, "srs::Heartbeat/v1-bc0b452bd919564b"),
        (
            "ControlRequest",
            72,
            2,
            "srs::ControlRequest/v1-531268fd27a95cbf",
        ),
        (
            "ControlResponse",
            4010,
            2,
            "srs::ControlResponse/v1-c64bcb8cdf2cb5ed",
        ),
    ];
    assert_eq!(cases, pinned);
}

#[test]
fn capacities_are_errors_not_truncations() {
    let too_many = vec![Circle::default(); MAX_OBSTACLES + 1];
    let e = WorldSpec::new([0.0; 2], [1.0; 2], &too_many).unwrap_err();
    assert_eq!(
        e.to_string(),
        "world.obstacles: 65 exceeds the capacity of 64"
    );
    assert!(Path::new(0, 1, &vec![PathNode::default(); MAX_PATH_NODES + 1]).is_err());
    assert!(Path::new(0, 1, &vec![PathNode::default(); MAX_PATH_NODES]).is_ok());
    assert!(MocapFrame::new(0, &[[0.0; 2]; MAX_MARKERS + 1]).is_err());
    assert!(Telemetry::new(0, MAX_MODULES + 1).is_err());
    assert!(GaitCommand::new(0, MAX_MODULES).is_ok());
    assert!(FixedStr::<4>::new("hello").is_err());
}

#[test]
fn marked_text_cuts_at_a_char_boundary() {
    let s = FixedStr::<8>::new_marked("ééééé");
    assert!(s.as_str().ends_with('…'), "{:?}", s.as_str());
    assert!(s.as_str().len() <= 8);
    assert_eq!(FixedStr::<8>::new_marked("ok").as_str(), "ok");
}

#[test]
fn topic_names_round_trip_and_bad_ones_are_named() {
    for t in Topic::ALL {
        let n = TopicName::parse(&t.service_name(3), 0).unwrap();
        assert_eq!(n.topic, t);
        if !t.is_global() {
            assert_eq!(n.snake, 3);
        }
        assert_eq!(
            TopicName::parse(t.as_str(), 5).unwrap().service_name(),
            t.service_name(5)
        );
    }
    let e = TopicName::parse("srs/0/stat", 0).unwrap_err().to_string();
    assert!(e.contains("\"stat\"") && e.contains("state"), "{e}");
    assert!(matches!(
        TopicName::parse("srs/x/state", 0),
        Err(TopicError::BadSnake(_))
    ));
    assert!(matches!(
        TopicName::parse("a/b/c/d", 0),
        Err(TopicError::Malformed(_))
    ));
}

#[test]
fn json_shows_only_the_used_part() {
    let p = Path::new(0, 9, &[PathNode::default(); 3]).unwrap();
    assert_eq!(p.to_json()["nodes"].as_array().unwrap().len(), 3);
    let f = Path::failed(0, 9, "goal inside obstacle 2");
    assert_eq!(f.to_json()["status"], "failed");
    assert_eq!(f.to_json()["reason"], "goal inside obstacle 2");
}

proptest::proptest! {
    #[test]
    fn pose_round_trips_through_srs_geom(x in -1.0e3f64..1.0e3, y in -1.0e3f64..1.0e3, t in -4.0f64..4.0) {
        let wire = Pose::new(x, y, t);
        let geom: srs_geom::Pose2 = wire.into();
        proptest::prop_assert_eq!((geom.x, geom.y, geom.theta), (x, y, t));
        proptest::prop_assert_eq!(Pose::from(geom), wire);
    }

    #[test]
    fn wrap_angle_lands_in_range(a in -1.0e4f64..1.0e4) {
        let w = wrap_angle(a);
        proptest::prop_assert!(w > -core::f64::consts::PI - 1e-12 && w <= core::f64::consts::PI + 1e-12);
        let k = ((a - w) / (2.0 * core::f64::consts::PI)).round();
        proptest::prop_assert!((a - w - k * 2.0 * core::f64::consts::PI).abs() < 1e-9);
    }

    #[test]
    fn fixed_str_round_trips_or_refuses(s in ".{0,40}") {
        match FixedStr::<24>::new(&s) {
            Ok(f) => proptest::prop_assert_eq!(f.as_str(), s.as_str()),
            Err(_) => proptest::prop_assert!(s.len() > 24),
        }
        proptest::prop_assert!(FixedStr::<24>::new_marked(&s).as_str().len() <= 24);
    }
}

#[test]
fn latched_topics_keep_a_history_for_late_joiners() {
    use crate::topic::Topic;
    for t in Topic::ALL {
        if !t.is_streamed() {
            assert!(
                t.qos().history >= 1,
                "{t:?} is latched but keeps no history"
            );
        }
    }
    assert!(!Topic::Path.is_streamed() && Topic::Command.is_streamed());
}
