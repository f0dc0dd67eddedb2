use super::*;
use srs_msgs::{PlanRequest, SnakeState};

fn with(mut s: Settings, setting: &str, v: Value) -> Settings {
    let e = s
        .iter_mut()
        .find(|(n, _)| *n == setting)
        .expect("a setting");
    e.1 = v;
    s
}

#[test]
fn the_station_settings_are_compatible_with_themselves() {
    let need = required_pubsub::<PlanRequest>();
    assert!(mismatches(&need, &need).is_empty());
    let ev = required_event(Topic::PlanRequest);
    assert!(mismatches(&ev, &ev).is_empty());
}

#[test]
fn the_ports_open_with_the_topic_qos() {
    for t in Topic::ALL {
        let q = t.qos();
        let s = station_pubsub(t);
        assert_eq!(
            (s.max_publishers, s.max_subscribers, s.max_nodes, s.history),
            (q.max_publishers, q.max_subscribers, q.max_nodes, q.history),
            "{t}"
        );
        // A tap's deeper buffer must fit.
        assert!(s.subscriber_buffer >= q.tap_buffer.max(q.subscriber_buffer));
        let e = station_event(t);
        assert_eq!(
            (e.max_notifiers, e.max_listeners),
            (q.max_publishers, q.max_subscribers)
        );
    }
}

#[test]
fn a_smaller_capacity_is_named_with_both_values() {
    let need = required_pubsub::<PlanRequest>();
    let have = with(need.clone(), "max_publishers", Value::AtLeast(1));
    let m = mismatches(&have, &need);
    assert_eq!(m.len(), 1, "{m:?}");
    assert_eq!(m[0].to_string(), "max_publishers 1 < 2 needed");
}

#[test]
fn a_larger_capacity_is_compatible() {
    let need = required_pubsub::<PlanRequest>();
    let have = with(need.clone(), "max_subscribers", Value::AtLeast(1000));
    let have = with(have, "history_size", Value::AtLeast(5));
    assert!(mismatches(&have, &need).is_empty());
}

#[test]
fn another_payload_is_named_by_type_and_size() {
    let need = required_pubsub::<PlanRequest>();
    let have = required_pubsub::<SnakeState>();
    let text: Vec<String> = mismatches(&have, &need)
        .iter()
        .map(ToString::to_string)
        .collect();
    let want_type = format!(
        "payload type {:?}, {:?} needed",
        srs_msgs::type_name_of::<SnakeState>(),
        srs_msgs::type_name_of::<PlanRequest>()
    );
    assert!(text.contains(&want_type), "{text:?}");
    if size_of::<SnakeState>() != size_of::<PlanRequest>() {
        assert!(
            text.iter().any(|t| t.starts_with("payload size ")),
            "{text:?}"
        );
    }
}

#[test]
fn the_overflow_behaviour_must_be_the_same() {
    let need = required_pubsub::<PlanRequest>();
    let have = with(
        need.clone(),
        "safe_overflow",
        Value::Exactly("false".into()),
    );
    let m = mismatches(&have, &need);
    assert_eq!(
        m.iter().map(ToString::to_string).collect::<Vec<_>>(),
        ["safe_overflow \"false\", \"true\" needed"]
    );
}

#[test]
fn an_event_service_with_fewer_listeners_is_named() {
    let need = required_event(Topic::State);
    let have = with(need.clone(), "max_listeners", Value::AtLeast(2));
    let m = mismatches(&have, &need);
    assert_eq!(m.len(), 1);
    assert_eq!(
        m[0].to_string(),
        format!(
            "max_listeners 2 < {} needed",
            Topic::State.qos().max_subscribers
        )
    );
}

#[test]
fn the_report_names_service_settings_and_owners() {
    let need = required_pubsub::<PlanRequest>();
    let have = with(need.clone(), "max_publishers", Value::AtLeast(1));
    let have = with(have, "max_nodes", Value::AtLeast(4));
    let i = Incompatible {
        service: "srs/0/plan_request".into(),
        mismatches: mismatches(&have, &need),
        owners: vec![
            NodeRef {
                name: "foreign".into(),
                pid: Some(42),
                state: "alive",
            },
            NodeRef {
                name: "?".into(),
                pid: None,
                state: "dead",
            },
        ],
    };
    assert_eq!(
        i.to_string(),
        "service srs/0/plan_request exists with settings the station cannot use: \
         max_publishers 1 < 2 needed, max_nodes 4 < 32 needed; \
         held by node foreign (pid 42), ? (pid ?, dead)"
    );
    let alone = Incompatible {
        owners: Vec::new(),
        ..i.clone()
    };
    assert!(alone.to_string().ends_with("; no node holds it"), "{alone}");
    let all = CheckError::Incompatible(vec![i, alone]).to_string();
    assert!(all.starts_with("2 service(s) of the pipeline"), "{all}");
    assert_eq!(all.lines().count(), 3, "{all}");
}

#[test]
fn only_a_supervisor_node_is_one() {
    let n = |name: &str| NodeRef {
        name: name.into(),
        pid: Some(1),
        state: "alive",
    };
    assert!(n("supervisor.launcher.0").is_supervisor());
    assert!(!n("sensing.sensing.0").is_supervisor());
    assert!(!n("supervisor").is_supervisor());
}
