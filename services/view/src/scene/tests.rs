use super::*;
use foxglove::Decode;
use proptest::prelude::*;
use srs_msgs::{Circle, FixedStr, Header, PathNode, Pose as MsgPose};

fn bytes<M: Message>(m: &M) -> Vec<u8> {
    // SAFETY: payloads are repr(C) plain data with explicit padding (see srs_runtime::payload_bytes).
    unsafe { core::slice::from_raw_parts((m as *const M).cast::<u8>(), size_of::<M>()) }.to_vec()
}

fn name(topic: Topic, snake: u16) -> TopicName {
    TopicName { topic, snake }
}

fn updates(out: &[Out]) -> Vec<(String, SceneUpdate)> {
    out.iter()
        .filter(|o| o.kind == Kind::Scene)
        .map(|o| (o.topic.clone(), SceneUpdate::decode(&o.data[..]).unwrap()))
        .collect()
}

fn entity_ids(out: &[Out]) -> Vec<String> {
    let mut ids: Vec<String> = updates(out)
        .iter()
        .flat_map(|(_, u)| u.entities.iter().map(|e| e.id.clone()))
        .collect();
    ids.sort();
    ids.dedup();
    ids
}

fn world() -> World {
    let mut w = World::zeroed();
    w.header = Header::new(3);
    w.header.stamp_ns = 5_000_000_000;
    w.world = WorldSpec::new(
        [0.0, 0.0],
        [4.0, 3.0],
        &[
            Circle {
                x: 1.0,
                y: 1.0,
                r: 0.2,
            },
            Circle {
                x: 2.0,
                y: 2.0,
                r: 0.3,
            },
        ],
    )
    .unwrap();
    w
}

fn node(x: f64, y: f64, theta: f64, alpha: f64) -> PathNode {
    PathNode {
        pose: MsgPose::new(x, y, theta),
        t: 0.0,
        alpha,
        w_left: 0.1,
        w_right: 0.15,
    }
}

fn path() -> Path {
    let nodes = [
        node(0.5, 0.5, 0.0, 0.0),
        node(1.5, 0.5, 0.0, 0.5),
        node(2.4, 0.7, 0.5, 0.0),
    ];
    Path::new(3, 7, &nodes).unwrap()
}

#[test]
fn world_path_goal_mocap_and_state_give_the_expected_entities() {
    let mut s = Scene::new();
    let out = s.ingest(name(Topic::World, 3), &bytes(&world()), 1);
    let ups = updates(&out);
    assert_eq!(ups[0].0, "srs/3/scene");
    let arena = ups[0].1.entities.iter().find(|e| e.id == "arena").unwrap();
    assert_eq!(arena.frame_id, FRAME);
    assert_eq!(arena.lines[0].points.len(), 4);
    assert_eq!(arena.lines[0].r#type, line_primitive::Type::LineLoop as i32);
    assert_eq!(arena.timestamp, Some(Timestamp::new(5, 0)));
    let obs = ups[0]
        .1
        .entities
        .iter()
        .find(|e| e.id == "obstacles")
        .unwrap();
    assert_eq!(obs.cylinders.len(), 2);
    let c = obs.cylinders[1];
    assert_eq!(c.size.unwrap().x, 0.6);
    assert_eq!(c.pose.unwrap().position.unwrap().x, 2.0);

    let out = s.ingest(name(Topic::Path, 3), &bytes(&path()), 2);
    let ups = updates(&out);
    let p = ups[0].1.entities.iter().find(|e| e.id == "path").unwrap();
    assert_eq!(p.lines[0].points.len(), 3);
    let b = ups[0].1.entities.iter().find(|e| e.id == "boxes").unwrap();
    assert_eq!(b.lines.len(), 2, "one box per segment");
    assert_eq!(
        b.lines[0].points.len(),
        5,
        "a straight box is a closed rectangle"
    );
    assert!(
        b.lines[1].points.len() > 5,
        "a turning box follows its arcs"
    );
    // The straight box spans w_right to the right and w_left to the left of the segment.
    let ys: Vec<f64> = b.lines[0].points.iter().map(|p| p.y).collect();
    let (lo, hi) = ys
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &y| (l.min(y), h.max(y)));
    assert!(
        (lo - 0.35).abs() < 1e-9 && (hi - 0.6).abs() < 1e-9,
        "{ys:?}"
    );

    let mut req = PlanRequest::zeroed();
    req.header = Header::new(3);
    req.goal = MsgPose::new(3.5, 2.5, 1.0);
    req.position_tolerance = 0.1;
    let out = s.ingest(name(Topic::PlanRequest, 3), &bytes(&req), 3);
    let g = updates(&out)[0].1.entities[0].clone();
    assert_eq!(g.id, "goal");
    assert_eq!(g.arrows.len(), 1);
    let q = g.arrows[0].pose.unwrap().orientation.unwrap();
    assert!((q.z - 0.5f64.sin()).abs() < 1e-12 && (q.w - 0.5f64.cos()).abs() < 1e-12);
    assert_eq!(g.cylinders[0].size.unwrap().x, 0.2);

    let markers: Vec<[f64; 2]> = (0..10).map(|i| [0.1 * i as f64, 0.5]).collect();
    let m = MocapFrame::new(3, &markers).unwrap();
    let out = s.ingest(name(Topic::Mocap, 3), &bytes(&m), 4);
    let body = updates(&out)[0].1.entities[0].clone();
    assert_eq!(body.id, "body");
    assert_eq!(body.lines[0].points.len(), 10);
    assert_eq!(body.spheres.len(), 10);
    assert!(
        body.spheres[0].size.unwrap().x > body.spheres[1].size.unwrap().x,
        "head first"
    );

    let mut st = SnakeState::new(3, 8).unwrap();
    st.pose_valid = 1;
    for i in 0..5 {
        st.pose = MsgPose::new(1.0 + 0.1 * i as f64, 1.0, 0.0);
        s.ingest(name(Topic::State, 3), &bytes(&st), 5 + i);
    }
    // A second later, the refresh carries every static entity and the track.
    let out = s.tick(2_000_000_000);
    assert_eq!(
        entity_ids(&out),
        ["arena", "boxes", "goal", "obstacles", "path", "track"]
    );
    let track = updates(&out)[0]
        .1
        .entities
        .iter()
        .find(|e| e.id == "track")
        .unwrap()
        .clone();
    assert_eq!(track.lines[0].points.len(), 5);
    assert_eq!(s.tick(2_000_000_001), Vec::new(), "nothing new is due");
}

#[test]
fn the_track_is_bounded_and_skips_tiny_moves() {
    let mut s = Scene::new();
    let mut st = SnakeState::new(0, 8).unwrap();
    st.pose_valid = 1;
    for i in 0..(TRACK_POINTS + 500) {
        st.pose = MsgPose::new(i as f64 * 0.01, 0.0, 0.0);
        s.ingest(name(Topic::State, 0), &bytes(&st), i as u64);
        st.pose.x += 0.0001; // below TRACK_STEP_M: no new point
        s.ingest(name(Topic::State, 0), &bytes(&st), i as u64);
    }
    assert_eq!(s.snakes[&0].track.len(), TRACK_POINTS);
    st.pose_valid = 0;
    assert_eq!(s.ingest(name(Topic::State, 0), &bytes(&st), 0), Vec::new());
}

#[test]
fn heartbeats_give_health_log_lines_and_stale_processes() {
    let mut s = Scene::new();
    let mut h = Heartbeat::zeroed();
    h.role = FixedStr::new("link").unwrap();
    h.implementation = FixedStr::new("sim").unwrap();
    h.pid = 42;
    h.state = RoleState::Ready as u8;
    h.errors = 3;
    let out = s.ingest(name(Topic::Heartbeat, 0), &bytes(&h), 1_000_000_000);
    let log = out.iter().find(|o| o.kind == Kind::Log).unwrap();
    assert_eq!(log.topic, LOG_TOPIC);
    let l = Log::decode(&log.data[..]).unwrap();
    assert_eq!(l.message, "link (sim) pid 42 snake 0: ready");
    let health = out.iter().find(|o| o.kind == Kind::Health).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&health.data).unwrap();
    assert_eq!(v["ready"], 1);
    assert_eq!(v["processes"][0]["errors"], 3);
    assert_eq!(v["processes"][0]["role"], "link");
    // The same state again: no log line.
    let out = s.ingest(name(Topic::Heartbeat, 0), &bytes(&h), 1_100_000_000);
    assert!(out.iter().all(|o| o.kind != Kind::Log));
    // Silent for over a second: stale, and logged as an error.
    let out = s.tick(2_200_000_000);
    let l = Log::decode(&out.iter().find(|o| o.kind == Kind::Log).unwrap().data[..]).unwrap();
    assert!(l.message.ends_with("stale"), "{}", l.message);
    assert_eq!(l.level, log::Level::Error as i32);
    // Forgotten after FORGET_NS.
    let out = s.tick(1_100_000_000 + FORGET_NS + 1);
    let v: serde_json::Value =
        serde_json::from_slice(&out.iter().find(|o| o.kind == Kind::Health).unwrap().data).unwrap();
    assert_eq!(v["processes"].as_array().unwrap().len(), 0);
}

#[test]
fn non_finite_empty_and_wrong_sized_inputs_draw_nothing_bad() {
    let mut s = Scene::new();
    let mut w = world();
    w.world.arena_min = [f64::NAN, 0.0];
    w.world.obstacles[0].r = f64::INFINITY;
    w.world.obstacles[1].x = f64::NAN;
    let out = s.ingest(name(Topic::World, 0), &bytes(&w), 0);
    for (_, u) in updates(&out) {
        for e in u.entities {
            assert!(e.lines.is_empty() && e.cylinders.is_empty(), "{e:?}");
        }
    }
    let mut p = path();
    p.nodes[1].pose.x = f64::NAN;
    p.nodes[0].alpha = f64::NAN;
    let out = s.ingest(name(Topic::Path, 0), &bytes(&p), 0);
    for (_, u) in updates(&out) {
        for e in u.entities {
            for l in e.lines {
                assert!(l.points.iter().all(|q| q.x.is_finite() && q.y.is_finite()));
            }
        }
    }
    // Counts past the capacity are clamped; a failed path and an empty mocap frame draw nothing.
    let mut p = Path::failed(0, 1, "no way");
    p.n_nodes = u16::MAX;
    s.ingest(name(Topic::Path, 0), &bytes(&p), 0);
    let mut m = MocapFrame::new(0, &[]).unwrap();
    s.ingest(name(Topic::Mocap, 0), &bytes(&m), 0);
    m.n_markers = u16::MAX;
    m.markers[0] = [f64::NAN, f64::NEG_INFINITY];
    let out = s.ingest(name(Topic::Mocap, 0), &bytes(&m), MOVING_PERIOD_NS);
    assert_eq!(
        updates(&out)[0].1.entities[0].spheres.len(),
        MAX_MARKERS_DRAWN - 1
    );
    let mut w = world();
    w.world.n_obstacles = u16::MAX;
    s.ingest(name(Topic::World, 0), &bytes(&w), 0);
    // A sample of the wrong size is ignored.
    assert_eq!(s.ingest(name(Topic::World, 0), &[0u8; 3], 0), Vec::new());
    assert_eq!(s.ingest(name(Topic::Heartbeat, 0), &[], 0), Vec::new());
}

const MAX_MARKERS_DRAWN: usize = srs_msgs::MAX_MARKERS;

#[test]
fn body_and_pose_are_sent_at_most_at_30_hz() {
    let mut s = Scene::new();
    let m = MocapFrame::new(0, &[[0.0, 0.0]]).unwrap();
    let mut st = SnakeState::new(0, 8).unwrap();
    st.pose_valid = 1;
    let (mut bodies, mut poses) = (0, 0);
    // one second of mocap at 120 Hz and state at 60 Hz
    for i in 0..120u64 {
        let now = i * 1_000_000_000 / 120;
        bodies += entity_ids(&s.ingest(name(Topic::Mocap, 0), &bytes(&m), now))
            .iter()
            .filter(|e| *e == "body")
            .count();
        if i % 2 == 0 {
            poses += entity_ids(&s.ingest(name(Topic::State, 0), &bytes(&st), now))
                .iter()
                .filter(|e| *e == "pose")
                .count();
        }
    }
    assert!((28..=31).contains(&bodies), "{bodies}");
    assert!((28..=31).contains(&poses), "{poses}");
}

#[test]
fn snakes_and_processes_are_bounded() {
    let mut s = Scene::new();
    let m = MocapFrame::new(0, &[[0.0, 0.0]]).unwrap();
    for id in 0..(MAX_SNAKES as u16 + 10) {
        s.ingest(name(Topic::Mocap, id), &bytes(&m), 0);
    }
    assert_eq!(s.snakes.len(), MAX_SNAKES);
    let mut h = Heartbeat::zeroed();
    for pid in 0..(MAX_PROCESSES as u32 + 10) {
        h.pid = pid;
        s.ingest(name(Topic::Heartbeat, 0), &bytes(&h), 0);
    }
    assert_eq!(s.processes.len(), MAX_PROCESSES);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn arbitrary_payload_bytes_never_panic(
        seed in proptest::collection::vec(any::<u8>(), 0..64),
        now in any::<u64>(),
        snake in any::<u16>(),
    ) {
        let mut s = Scene::new();
        for topic in Topic::ALL {
            let size = srs_recorder::schema::def_of(topic).cdr_size();
            let data: Vec<u8> = (0..size).map(|i| seed.get(i % seed.len().max(1)).copied().unwrap_or(0) ^ (i as u8)).collect();
            let _ = s.ingest(name(topic, snake), &data, now);
            let _ = s.ingest(name(topic, snake), &data[..size / 2], now);
        }
        let _ = s.tick(now);
        let _ = s.tick(now.wrapping_add(REFRESH_NS));
    }
}
