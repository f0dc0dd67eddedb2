use super::*;
use crate::read::tests::{MS, state, telemetry};
use crate::{Recorder, RecorderOptions};
use mcap::{WriteOptions, records::MessageHeader};
use proptest::prelude::*;
use std::io::Cursor;

/// 50 telemetry samples (10 ms apart) and a state 1 ms after every second one, in small chunks.
fn recorded(chunk: u64) -> Vec<u8> {
    let opts = RecorderOptions {
        chunk_size: chunk,
        ..RecorderOptions::default()
    };
    let mut r = Recorder::with_options(Cursor::new(Vec::new()), opts).unwrap();
    for seq in 1..=50 {
        let t = seq * 10 * MS;
        r.record("srs/0/telemetry", &telemetry(seq), t, t, seq)
            .unwrap();
        if seq % 2 == 0 {
            r.record("srs/0/state", &state(seq / 2), t + MS, t, seq / 2)
                .unwrap();
        }
    }
    r.finish().unwrap().1.into_inner()
}

#[test]
fn a_whole_file_replays_every_sample_in_log_time_order() {
    let rec = open(&recorded(4096)).unwrap();
    assert!(rec.problems.is_empty(), "{:?}", rec.problems);
    assert!(rec.stopped.is_none(), "{:?}", rec.stopped);
    assert_eq!(rec.samples.len(), 75);
    assert_eq!(rec.tracks.len(), 2);
    assert!(rec.samples.windows(2).all(|w| w[0].log_ns <= w[1].log_ns));
    assert_eq!(rec.start_ns, 10 * MS);
    let first = &rec.samples[0];
    assert_eq!(first.name.service_name(), "srs/0/telemetry");
    assert_eq!(first.bytes, telemetry(1));
    assert_eq!(rec.samples[2].bytes, state(1));
    assert_eq!(seq_of(Topic::Telemetry, &rec.samples[3].bytes), 3);
}

#[test]
fn derived_channels_are_left_out_without_a_problem() {
    let mut r = Recorder::new(Cursor::new(Vec::new())).unwrap();
    r.record("srs/0/telemetry", &telemetry(1), 10 * MS, 10 * MS, 1)
        .unwrap();
    r.add_extra_channel("srs/0/scene", "json", "Scene", "jsonschema", b"{}")
        .unwrap();
    r.record_extra("srs/0/scene", b"{}", 11 * MS).unwrap();
    let rec = open(&r.finish().unwrap().1.into_inner()).unwrap();
    assert!(rec.problems.is_empty(), "{:?}", rec.problems);
    assert_eq!(rec.derived, ["srs/0/scene"]);
    assert_eq!(rec.samples.len(), 1);
}

#[test]
fn filters_by_time_topic_and_snake() {
    let rec = open(&recorded(4096)).unwrap();
    let f = Filter {
        start_s: Some(0.1),
        end_s: Some(0.2),
        ..Filter::default()
    };
    // log times 110..=210 ms: telemetry 11..=20 (20 at 0.19 s from 10 ms, 21 at 0.2 s) ...
    let sel = f.select(&rec);
    assert!(
        sel.iter()
            .all(|s| (110 * MS..=210 * MS).contains(&s.log_ns))
    );
    assert_eq!(sel.len(), 11 + 5);
    let f = Filter {
        topics: vec![Topic::State],
        ..Filter::default()
    };
    assert_eq!(f.select(&rec).len(), 25);
    let f = Filter {
        snakes: vec![3],
        ..Filter::default()
    };
    assert!(f.select(&rec).is_empty());
}

#[test]
fn pacing_follows_log_time_over_speed() {
    assert_eq!(due_after_ns(100, 100, 1.0), Some(0));
    assert_eq!(due_after_ns(0, 1_000_000_000, 1.0), Some(1_000_000_000));
    assert_eq!(due_after_ns(0, 1_000_000_000, 4.0), Some(250_000_000));
    assert_eq!(due_after_ns(0, 1_000, 0.0), None);
    assert_eq!(due_after_ns(0, 1_000, f64::NAN), None);
    assert_eq!(due_after_ns(500, 100, 1.0), Some(0));
}

#[test]
fn a_looped_pass_numbers_on() {
    let mut b = telemetry(7);
    add_to_seq(Topic::Telemetry, &mut b, 50);
    assert_eq!(seq_of(Topic::Telemetry, &b), 57);
    let mut short = vec![0u8; 3];
    add_to_seq(Topic::Telemetry, &mut short, 1);
    assert_eq!(seq_of(Topic::Telemetry, &short), 0);
}

/// A file crafted with the mcap writer: telemetry of this build, and a state channel that says
/// layout version 2 (a newer station), and one of a wrong size.
fn crafted() -> Vec<u8> {
    let mut w = WriteOptions::new()
        .chunk_size(Some(1024))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w.add_schema("srs_msgs/msg/X", "ros2msg", b"").unwrap();
    let meta = |ty: &str, v: &str| {
        let mut m = BTreeMap::new();
        m.insert("type_name".to_owned(), ty.to_owned());
        m.insert("layout_version".to_owned(), v.to_owned());
        m
    };
    let tel = w
        .add_channel(
            schema,
            "srs/0/telemetry",
            "cdr",
            &meta(crate::type_name(Topic::Telemetry), "1"),
        )
        .unwrap();
    let st = w
        .add_channel(
            schema,
            "srs/0/state",
            "cdr",
            &meta("srs::SnakeState/v2", "2"),
        )
        .unwrap();
    let cmd = w
        .add_channel(
            schema,
            "srs/0/command",
            "cdr",
            &meta(crate::type_name(Topic::Command), "1"),
        )
        .unwrap();
    for seq in 1..=20u64 {
        let h = |channel_id| MessageHeader {
            channel_id,
            sequence: seq as u32,
            log_time: seq * MS,
            publish_time: seq * MS,
        };
        let mut data = CDR_HEADER.to_vec();
        data.extend(telemetry(seq));
        w.write_to_known_channel(&h(tel), &data).unwrap();
        let mut data = CDR_HEADER.to_vec();
        data.extend(state(seq));
        data.extend([0; 8]);
        w.write_to_known_channel(&h(st), &data).unwrap();
        w.write_to_known_channel(&h(cmd), &[0, 1, 0, 0, 1, 2, 3])
            .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn an_unknown_layout_version_skips_that_channel_only() {
    let rec = open(&crafted()).unwrap();
    assert_eq!(rec.samples.len(), 20);
    assert!(
        rec.samples
            .iter()
            .all(|s| s.name.service_name() == "srs/0/telemetry")
    );
    assert_eq!(rec.problems.len(), 2, "{:?}", rec.problems);
    let text: Vec<String> = rec.problems.iter().map(|p| p.to_string()).collect();
    let state = text.iter().find(|t| t.contains("srs/0/state")).unwrap();
    assert!(
        state.contains("layout version 2")
            && state.contains("at byte ")
            && state.contains("(20 messages skipped)"),
        "{state}"
    );
    let cmd = text.iter().find(|t| t.contains("srs/0/command")).unwrap();
    assert!(
        cmd.contains("a message of 7 bytes") && cmd.contains("(20 messages skipped)"),
        "{cmd}"
    );
    let p = &rec.problems[0];
    assert!(p.offset > 8 && p.channel.is_some());
}

#[test]
fn not_an_mcap_file_is_an_error() {
    assert!(open(b"").is_err());
    assert!(open(b"hello world, this is no mcap").is_err());
}

#[test]
fn a_corrupt_chunk_is_skipped_and_named() {
    let mut file = recorded(2048);
    let whole = open(&file).unwrap();
    let mut chunks = Vec::new();
    walk_records(&file, &mut |at, op, body| {
        if op == op::CHUNK {
            chunks.push((at, body.len()));
        }
    });
    assert!(chunks.len() > 3, "{chunks:?}");
    // the last bytes of the second chunk's compressed records
    let (at, len) = chunks[1];
    file[at + 9 + len - 4] ^= 0xff;
    let rec = open(&file).unwrap();
    assert!(rec.samples.len() < whole.samples.len());
    let p = rec
        .problems
        .iter()
        .find(|p| p.offset == at as u64)
        .unwrap_or_else(|| panic!("{:?}", rec.problems));
    assert!(p.to_string().contains("corrupt chunk"), "{p}");
    // the chunks after it still replay
    assert!(rec.samples.contains(whole.samples.last().unwrap()));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let _ = open(&bytes);
        let mut with_magic = mcap::MAGIC.to_vec();
        with_magic.extend(&bytes);
        let _ = open(&with_magic);
        let _ = crate::read::inspect(&with_magic);
    }

    #[test]
    fn a_cut_file_replays_its_readable_prefix(frac in 0.0f64..1.0) {
        let file = recorded(2048);
        let cut = 8 + ((file.len() - 8) as f64 * frac) as usize;
        let whole = open(&file).unwrap();
        let rec = open(&file[..cut]).unwrap();
        // a prefix of the whole file's samples (per channel, in order), and the cut named
        prop_assert!(rec.stopped.is_some() || cut == file.len());
        prop_assert!(rec.samples.len() <= whole.samples.len());
        for s in &rec.samples {
            prop_assert!(whole.samples.contains(s));
        }
        let info = crate::read::inspect(&file[..cut]).unwrap();
        let n: u64 = info.channels.values().map(|c| c.stats.messages).sum();
        prop_assert_eq!(n as usize, rec.samples.len());
    }

    #[test]
    fn every_byte_flipped_never_panics(at in 0usize..4096, x in 1u8..=255) {
        let mut file = recorded(1024);
        let at = at % file.len();
        file[at] ^= x;
        let _ = open(&file);
        // `srs info` reads the same way
        let _ = crate::read::inspect(&file);
    }
}

fn sample(topic: &str, log_ms: u64, stamp: u64) -> Sample {
    let name = TopicName::parse(topic, 0).unwrap();
    let mut bytes = vec![0u8; def_of(name.topic).cdr_size()];
    bytes[16..24].copy_from_slice(&stamp.to_le_bytes());
    Sample {
        name,
        log_ns: log_ms * 100_000, // 0.1 ms units
        publish_ns: stamp,
        bytes,
    }
}

fn order_of(samples: &[Sample]) -> Vec<String> {
    let refs: Vec<&Sample> = samples.iter().collect();
    let held = |i: usize| refs[i].name.topic == Topic::State;
    let input = |i: usize| matches!(refs[i].name.topic, Topic::Telemetry | Topic::Mocap);
    causal_order(&refs, &held, &input)
        .into_iter()
        .map(|i| {
            let s = refs[i];
            format!("{}{}", &s.name.topic.as_str()[..1], s.publish_ns)
        })
        .collect()
}

#[test]
fn an_output_goes_after_the_input_of_its_stamp() {
    // one recorder pass (0.1 ms apart): state logged before the telemetry it came from
    let s = [
        sample("srs/0/mocap", 10, 1),
        sample("srs/0/state", 11, 1),
        sample("srs/0/telemetry", 12, 1),
        sample("srs/0/mocap", 100, 2),
    ];
    assert_eq!(order_of(&s), ["m1", "t1", "s1", "m2"]);
}

#[test]
fn inputs_are_merged_by_stamp_each_service_in_its_order() {
    // a stalled recorder read telemetry 1 before mocap 1, and mocap 2 in the same pass
    let s = [
        sample("srs/0/telemetry", 10, 1),
        sample("srs/0/mocap", 11, 1),
        sample("srs/0/mocap", 12, 2),
        sample("srs/0/state", 13, 1),
        sample("srs/0/command", 14, 900),
    ];
    assert_eq!(order_of(&s), ["t1", "m1", "s1", "m2", "c900"]);
}

#[test]
fn an_output_goes_after_the_inputs_of_earlier_recorder_passes() {
    // mocap 2 was logged 3 ms before the state: published before it, so the role had it
    let s = [
        sample("srs/0/mocap", 10, 1),
        sample("srs/0/telemetry", 11, 1),
        sample("srs/0/mocap", 50, 2),
        sample("srs/0/state", 80, 1),
        sample("srs/0/mocap", 200, 3),
    ];
    assert_eq!(order_of(&s), ["m1", "t1", "m2", "s1", "m3"]);
}

#[test]
fn every_13th_byte_flipped_never_aborts_srs_info() {
    let file = recorded(1024);
    for at in (0..file.len()).step_by(13) {
        for x in [0xffu8, 0x80, 0x01] {
            let mut f = file.clone();
            f[at] ^= x;
            let _ = open(&f);
            let _ = crate::read::inspect(&f);
        }
    }
}
