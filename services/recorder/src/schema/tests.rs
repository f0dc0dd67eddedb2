use super::*;
use core::mem::{offset_of, size_of};
use srs_msgs::{
    GaitCommand, Heartbeat, MocapFrame, Path, PlanRequest, SnakeState, Steering, Telemetry, World,
};

fn leaf_bytes(ty: Ty) -> usize {
    match ty {
        Ty::Prim(p) => p.size(),
        Ty::Array(p, n) => p.size() * n,
        _ => unreachable!("leaves are primitives"),
    }
}

fn offset(d: &Def, path: &str) -> usize {
    d.leaves()
        .into_iter()
        .find(|(p, _, _)| {
            p == path || p.starts_with(&format!("{path}.")) || p.starts_with(&format!("{path}["))
        })
        .unwrap_or_else(|| panic!("{}: no field {path}", d.name))
        .1
}

/// The schema's fields, laid end to end with no padding, fill exactly `size_of::<T>()`, and CDR's
/// alignment inserts nothing: the raw bytes are the CDR body.
fn exact<T>(d: &Def) {
    let sum: usize = d.leaves().into_iter().map(|(_, _, t)| leaf_bytes(t)).sum();
    assert_eq!(sum, size_of::<T>(), "{}: fields sum to {sum}", d.name);
    assert_eq!(d.cdr_size(), size_of::<T>(), "{}: CDR padded", d.name);
    let mut packed = 0;
    for (path, off, ty) in d.leaves() {
        assert_eq!(
            off, packed,
            "{}: {path} is not where the layout has it",
            d.name
        );
        packed += leaf_bytes(ty);
    }
}

macro_rules! at {
    ($t:ty, $d:expr, $($f:tt)+) => {
        assert_eq!(
            offset(&$d, &stringify!($($f)+).replace(' ', "")),
            offset_of!($t, $($f)+),
            "{}.{}", $d.name, stringify!($($f)+)
        );
    };
}

#[test]
fn telemetry() {
    exact::<Telemetry>(def_of(Topic::Telemetry));
    at!(Telemetry, def_of(Topic::Telemetry), header.seq);
    at!(Telemetry, def_of(Topic::Telemetry), header.origin_ns);
    at!(Telemetry, def_of(Topic::Telemetry), vented);
    at!(Telemetry, def_of(Topic::Telemetry), cmd_seq);
    at!(Telemetry, def_of(Topic::Telemetry), angle);
    at!(Telemetry, def_of(Topic::Telemetry), raw);
    at!(Telemetry, def_of(Topic::Telemetry), duty_b);
    at!(Telemetry, def_of(Topic::Telemetry), rtt_ns);
}

#[test]
fn mocap_frame() {
    exact::<MocapFrame>(def_of(Topic::Mocap));
    at!(MocapFrame, def_of(Topic::Mocap), n_markers);
    at!(MocapFrame, def_of(Topic::Mocap), markers);
}

#[test]
fn snake_state() {
    exact::<SnakeState>(def_of(Topic::State));
    at!(SnakeState, def_of(Topic::State), pose.theta);
    at!(SnakeState, def_of(Topic::State), period);
    at!(SnakeState, def_of(Topic::State), amplitudes_valid);
    at!(SnakeState, def_of(Topic::State), amp_neg);
}

#[test]
fn world() {
    exact::<World>(def_of(Topic::World));
    assert_eq!(
        offset(def_of(Topic::World), "world.obstacles[63].r"),
        size_of::<World>() - 8
    );
}

#[test]
fn plan_request() {
    exact::<PlanRequest>(def_of(Topic::PlanRequest));
    at!(PlanRequest, def_of(Topic::PlanRequest), goal.theta);
    at!(PlanRequest, def_of(Topic::PlanRequest), planner);
    at!(PlanRequest, def_of(Topic::PlanRequest), robot.primitives);
    at!(PlanRequest, def_of(Topic::PlanRequest), robot.n_calibration);
    at!(PlanRequest, def_of(Topic::PlanRequest), world.n_obstacles);
}

#[test]
fn path() {
    exact::<Path>(def_of(Topic::Path));
    at!(Path, def_of(Topic::Path), n_nodes);
    at!(Path, def_of(Topic::Path), reason);
    at!(Path, def_of(Topic::Path), nodes);
}

#[test]
fn steering() {
    exact::<Steering>(def_of(Topic::Steering));
    at!(Steering, def_of(Topic::Steering), status);
}

#[test]
fn gait_command() {
    exact::<GaitCommand>(def_of(Topic::Command));
    at!(GaitCommand, def_of(Topic::Command), iteration);
    at!(GaitCommand, def_of(Topic::Command), controller);
    at!(GaitCommand, def_of(Topic::Command), desired_neg);
}

#[test]
fn heartbeat() {
    exact::<Heartbeat>(def_of(Topic::Heartbeat));
    at!(Heartbeat, def_of(Topic::Heartbeat), implementation);
    at!(Heartbeat, def_of(Topic::Heartbeat), pid);
    at!(Heartbeat, def_of(Topic::Heartbeat), uptime_ns);
    at!(Heartbeat, def_of(Topic::Heartbeat), last_error);
}

#[test]
fn schema_text_is_valid_ros2msg() {
    for topic in Topic::ALL {
        let text = def_of(topic).ros2msg();
        for line in text.lines() {
            if line.starts_with("===") || line.starts_with("MSG: ") {
                continue;
            }
            let (ty, name) = line.split_once(' ').expect("type and name");
            assert!(!ty.contains("[]"), "{line}: only fixed arrays");
            let ok = name.starts_with(|c: char| c.is_ascii_lowercase())
                && name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                && !name.contains("__")
                && !name.ends_with('_');
            assert!(ok, "{line}: field name");
        }
    }
    let text = def_of(Topic::Path).ros2msg();
    assert!(text.starts_with("srs_msgs/Header header\nuint64 request_id\n"));
    assert_eq!(text.matches("MSG: ").count(), 4, "{text}");
    assert!(text.contains(&format!("{}\nMSG: srs_msgs/PathNode\n", "=".repeat(80))));
}
