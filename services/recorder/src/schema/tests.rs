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
    exact::<Telemetry>(&TELEMETRY);
    at!(Telemetry, TELEMETRY, header.seq);
    at!(Telemetry, TELEMETRY, header.origin_ns);
    at!(Telemetry, TELEMETRY, vented);
    at!(Telemetry, TELEMETRY, cmd_seq);
    at!(Telemetry, TELEMETRY, angle);
    at!(Telemetry, TELEMETRY, raw);
    at!(Telemetry, TELEMETRY, duty_b);
    at!(Telemetry, TELEMETRY, rtt_ns);
}

#[test]
fn mocap_frame() {
    exact::<MocapFrame>(&MOCAP_FRAME);
    at!(MocapFrame, MOCAP_FRAME, n_markers);
    at!(MocapFrame, MOCAP_FRAME, markers);
}

#[test]
fn snake_state() {
    exact::<SnakeState>(&SNAKE_STATE);
    at!(SnakeState, SNAKE_STATE, pose.theta);
    at!(SnakeState, SNAKE_STATE, period);
    at!(SnakeState, SNAKE_STATE, amplitudes_valid);
    at!(SnakeState, SNAKE_STATE, amp_neg);
}

#[test]
fn world() {
    exact::<World>(&WORLD);
    assert_eq!(
        offset(&WORLD, "world.obstacles[63].r"),
        size_of::<World>() - 8
    );
}

#[test]
fn plan_request() {
    exact::<PlanRequest>(&PLAN_REQUEST);
    at!(PlanRequest, PLAN_REQUEST, goal.theta);
    at!(PlanRequest, PLAN_REQUEST, planner);
    at!(PlanRequest, PLAN_REQUEST, robot.primitives);
    at!(PlanRequest, PLAN_REQUEST, robot.n_calibration);
    at!(PlanRequest, PLAN_REQUEST, world.n_obstacles);
}

#[test]
fn path() {
    exact::<Path>(&PATH);
    at!(Path, PATH, n_nodes);
    at!(Path, PATH, reason);
    at!(Path, PATH, nodes);
}

#[test]
fn steering() {
    exact::<Steering>(&STEERING);
    at!(Steering, STEERING, status);
}

#[test]
fn gait_command() {
    exact::<GaitCommand>(&GAIT_COMMAND);
    at!(GaitCommand, GAIT_COMMAND, iteration);
    at!(GaitCommand, GAIT_COMMAND, controller);
    at!(GaitCommand, GAIT_COMMAND, desired_neg);
}

#[test]
fn heartbeat() {
    exact::<Heartbeat>(&HEARTBEAT);
    at!(Heartbeat, HEARTBEAT, implementation);
    at!(Heartbeat, HEARTBEAT, pid);
    at!(Heartbeat, HEARTBEAT, uptime_ns);
    at!(Heartbeat, HEARTBEAT, last_error);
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
    let text = PATH.ros2msg();
    assert!(text.starts_with("srs_msgs/Header header\nuint64 request_id\n"));
    assert_eq!(text.matches("MSG: ").count(), 4, "{text}");
    assert!(text.contains(&format!("{}\nMSG: srs_msgs/PathNode\n", "=".repeat(80))));
}
