use super::*;
use core::mem::offset_of;
use srs_msgs::*;

/// The raw bytes of a payload are its CDR body (docs/recording.md) and its C/Python mirrors carry
/// no padding of their own: every byte belongs to a field, in order.
#[test]
fn every_struct_is_contiguous_in_field_order() {
    for s in all_structs() {
        let mut end = 0;
        for f in s.fields {
            assert_eq!(
                f.offset, end,
                "{}.{} starts past a gap",
                s.rust_name, f.name
            );
            assert_eq!(
                f.offset % elem_align(&f.ty),
                0,
                "{}.{} misaligned",
                s.rust_name,
                f.name
            );
            end = f.offset + f.size;
        }
        assert_eq!(end, s.size, "{} has tail padding", s.rust_name);
    }
}

fn elem_align(t: &Ty) -> usize {
    match t.element().0 {
        Ty::Prim(p) => p.size(),
        Ty::Struct(s) => s.align,
        Ty::Str(_) => 2,
        Ty::Array(..) => unreachable!(),
    }
}

/// The derive's offsets against `offset_of!` written out here, field by field (public fields;
/// the contiguity test above covers the reserved ones between them).
macro_rules! offsets {
    ($t:ty { $($f:ident),* $(,)? }) => {{
        let l = srs_msgs::layout::layout_of::<$t>();
        $(
            let field = l.fields.iter().find(|x| x.name == stringify!($f))
                .unwrap_or_else(|| panic!("{} has no field {}", l.rust_name, stringify!($f)));
            assert_eq!(field.offset, offset_of!($t, $f), "{}.{}", l.rust_name, stringify!($f));
        )*
        let public = l.fields.iter().filter(|x| !x.is_reserved()).count();
        assert_eq!(public, [$(stringify!($f)),*].len(), "{}: fields not listed here", l.rust_name);
    }};
}

#[test]
fn offsets_equal_offset_of() {
    offsets!(Header {
        snake,
        seq,
        stamp_ns,
        origin_ns
    });
    offsets!(Pose { x, y, theta });
    offsets!(Telemetry {
        header,
        n_modules,
        link_up,
        vented,
        cmd_seq,
        robot_time_ns,
        gait_phase,
        angle,
        raw,
        duty_a,
        duty_b,
        rssi_dbm,
        loss,
        rtt_ns
    });
    offsets!(MocapFrame {
        header,
        capture_ns,
        frame,
        n_markers,
        markers
    });
    offsets!(SnakeState {
        header,
        pose,
        speed,
        gait_phase,
        period,
        n_modules,
        pose_valid,
        amplitudes_valid,
        angle,
        amp_pos,
        amp_neg
    });
    offsets!(Circle { x, y, r });
    offsets!(WorldSpec {
        arena_min,
        arena_max,
        n_obstacles,
        obstacles
    });
    offsets!(World { header, world });
    offsets!(CalibrationRow {
        phi,
        speed,
        left,
        right,
        radius
    });
    offsets!(RobotSpec {
        speed,
        step,
        alpha_max,
        box_width,
        box_max_shift,
        primitives,
        n_calibration,
        calibration
    });
    offsets!(PlanRequest {
        header,
        request_id,
        start,
        goal,
        position_tolerance,
        heading_tolerance,
        time_limit,
        planner,
        robot,
        world
    });
    offsets!(PathNode {
        pose,
        t,
        alpha,
        w_left,
        w_right
    });
    offsets!(Path {
        header,
        request_id,
        length,
        plan_time,
        status,
        planner,
        n_nodes,
        reason,
        nodes
    });
    offsets!(Steering {
        header,
        phi,
        cross_track,
        request_id,
        waypoint,
        n_waypoints,
        status
    });
    offsets!(GaitCommand {
        header,
        frequency,
        phase_delay,
        phi,
        iteration,
        n_modules,
        enable,
        controller,
        duty_pos,
        duty_neg,
        desired_pos,
        desired_neg
    });
    offsets!(Heartbeat {
        header,
        role,
        implementation,
        pid,
        state,
        uptime_ns,
        msgs_in,
        msgs_out,
        errors,
        last_error
    });
    offsets!(ControlRequest {
        op,
        role,
        implementation
    });
    offsets!(ControlResponse { ok, text });
}

#[test]
fn type_names_are_what_iceoryx2_is_given() {
    for t in Topic::ALL {
        let name = srs_msgs::with_payload!(t, M => srs_msgs::type_name_of::<M>());
        assert_eq!(name, payload_of(t).type_name(), "{t}");
        assert!(name.starts_with(payload_of(t).base_name));
    }
}

#[test]
fn codes_are_unique_and_names_are_constants() {
    for e in enums() {
        let mut v: Vec<u8> = e.variants.iter().map(|v| v.value).collect();
        v.sort_unstable();
        v.dedup();
        assert_eq!(v.len(), e.variants.len(), "{}", e.name);
    }
    assert_eq!(upper_snake("OpenLoop"), "OPEN_LOOP");
    assert_eq!(upper_snake("PathStatus"), "PATH_STATUS");
    assert_eq!(upper_snake("Ps"), "PS");
}

#[test]
fn schema_lists_every_topic_with_its_qos() {
    let v = json();
    let topics = v["topics"].as_array().unwrap();
    assert_eq!(topics.len(), Topic::ALL.len());
    let hb = topics.iter().find(|t| t["topic"] == "heartbeat").unwrap();
    assert_eq!(hb["service"], "srs/heartbeat");
    assert_eq!(
        hb["qos"]["max_publishers"],
        Topic::Heartbeat.qos().max_publishers
    );
    let st = topics.iter().find(|t| t["topic"] == "state").unwrap();
    assert_eq!(st["event"], "srs/{snake}/state/event");
    let markers = v["types"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "MocapFrame")
        .unwrap()["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["name"] == "markers")
        .unwrap()
        .clone();
    assert_eq!(markers["array"], serde_json::json!([MAX_MARKERS, 2]));
    assert_eq!(markers["unit"], "m");
    // Text that reaches a Python string or a C comment cannot end it early.
    assert!(!python_module().contains("\"\"\"\"\"\""));
    assert!(!c_header().contains("*/ */"));
}
