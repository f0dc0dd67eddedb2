use super::*;
use foxglove::Decode;
use foxglove::messages::SceneUpdate;
use srs_msgs::{Circle, Message, MocapFrame, World, WorldSpec};
use std::io::Cursor;

fn bytes<M: Message>(m: &M) -> Vec<u8> {
    // SAFETY: payloads are repr(C) plain data with explicit padding.
    unsafe { core::slice::from_raw_parts((m as *const M).cast::<u8>(), size_of::<M>()) }.to_vec()
}

#[test]
fn a_recording_carries_the_scene_channels() {
    let mut rec = Recorder::new(Cursor::new(Vec::new())).unwrap();
    let mut scene = SceneRecording::new();
    let mut w = World::zeroed();
    let c = Circle {
        x: 1.0,
        y: 1.0,
        r: 0.2,
    };
    w.world = WorldSpec::new([0.0, 0.0], [3.0, 2.0], &[c]).unwrap();
    let world = TopicName {
        topic: Topic::World,
        snake: 0,
    };
    let mocap = TopicName {
        topic: Topic::Mocap,
        snake: 0,
    };
    let m = MocapFrame::new(0, &[[0.5, 0.5], [0.6, 0.5]]).unwrap();
    for (i, (name, b)) in [(world, bytes(&w)), (mocap, bytes(&m))].iter().enumerate() {
        let t = 1_000 + i as u64 * 100_000_000;
        rec.record(&name.service_name(), b, t, t, 1).unwrap();
        scene.sample(*name, b, t);
        scene.write(&mut rec, t).unwrap();
    }
    let (_, out) = rec.finish().unwrap();
    let data = out.into_inner();
    let msgs: Vec<_> = mcap::MessageStream::new(&data)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "srs/0/scene")
        .collect();
    assert!(!msgs.is_empty());
    let ch = &msgs[0].channel;
    assert_eq!(ch.message_encoding, "protobuf");
    assert_eq!(ch.schema.as_ref().unwrap().name, "foxglove.SceneUpdate");
    assert_eq!(ch.schema.as_ref().unwrap().encoding, "protobuf");
    let ids: Vec<String> = msgs
        .iter()
        .flat_map(|m| SceneUpdate::decode(&m.data[..]).unwrap().entities)
        .map(|e| e.id)
        .collect();
    for id in ["arena", "obstacles", "body"] {
        assert!(ids.iter().any(|i| i == id), "{id} in {ids:?}");
    }
    // the raw channels are there too, untouched
    assert!(
        mcap::MessageStream::new(&data)
            .unwrap()
            .any(|m| m.unwrap().channel.topic == "srs/0/world")
    );
}

#[test]
fn the_layout_plots_fields_that_exist() {
    let layout: serde_json::Value =
        serde_json::from_str(include_str!("../../../deploy/foxglove/srs-layout.json")).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let mut checked = 0;
    for (id, cfg) in configs {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, field) = path.split_once('.').unwrap();
            let name = TopicName::parse(topic, 0).unwrap_or_else(|e| panic!("{id}: {path}: {e}"));
            let (field, index) = field.split_once('[').unwrap();
            let index: usize = index.trim_end_matches(']').parse().unwrap();
            let leaf = def_of(name.topic)
                .leaves()
                .into_iter()
                .find(|(p, _, _)| p == field)
                .unwrap_or_else(|| panic!("{id}: {path}: no field {field}"));
            match leaf.2 {
                srs_recorder::schema::Ty::Array(_, n) => assert!(index < n, "{path}"),
                t => panic!("{path}: {t:?} is not an array"),
            }
            checked += 1;
        }
    }
    assert!(checked >= 16, "{checked}");
    for (id, topic) in [
        ("3D!scene", "srs/0/scene"),
        ("RosOut!log", scene::LOG_TOPIC),
    ] {
        let cfg = &configs[id];
        let named = cfg["topics"].get(topic).is_some() || cfg["topicToRender"] == topic;
        assert!(named, "{id} shows {topic}");
    }
    assert_eq!(configs["3D!scene"]["followTf"], scene::FRAME);
    assert_eq!(configs["Table!health"]["topicPath"], "srs/health.processes");
}
