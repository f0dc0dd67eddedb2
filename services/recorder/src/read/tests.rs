use super::*;
use crate::{Recorder, RecorderOptions};
use mcap::Summary;
use srs_msgs::{Heartbeat, Message, SnakeState, Telemetry};
use std::cell::RefCell;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::rc::Rc;

pub(crate) const MS: u64 = 1_000_000;

pub(crate) fn bytes_of<T: Message>(m: &T) -> Vec<u8> {
    // SAFETY: the payloads are #[repr(C)] plain data with explicit padding, zero-initialised.
    unsafe { core::slice::from_raw_parts((m as *const T).cast::<u8>(), size_of::<T>()) }.to_vec()
}

pub(crate) fn telemetry(seq: u64) -> Vec<u8> {
    let mut t = Telemetry::new(0, 4).unwrap();
    t.header.seq = seq;
    t.header.stamp_ns = seq * 10 * MS;
    t.angle[1] = seq as f64 * 0.01;
    t.raw[3] = seq as u16;
    bytes_of(&t)
}

/// Records telemetry `seq`, stamped and received at `t`.
fn telemetry_at<W: Write + Seek>(r: &mut Recorder<W>, seq: u64, t: u64) {
    r.record("srs/0/telemetry", &telemetry(seq), t, t, seq)
        .unwrap();
}

pub(crate) fn state(seq: u64) -> Vec<u8> {
    let mut s = SnakeState::new(0, 4).unwrap();
    s.header.seq = seq;
    s.pose.theta = -(seq as f64);
    bytes_of(&s)
}

/// A file that can be looked at while the writer still holds it (the disk at a kill).
#[derive(Clone, Default)]
struct Shared(Rc<RefCell<Cursor<Vec<u8>>>>);

impl Shared {
    fn snapshot(&self) -> Vec<u8> {
        self.0.borrow().get_ref().clone()
    }
}
impl Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
impl Seek for Shared {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(p)
    }
}

fn recorded() -> Vec<u8> {
    let mut r = Recorder::new(Cursor::new(Vec::new())).unwrap();
    for seq in 1..=100 {
        telemetry_at(&mut r, seq, seq * 10 * MS);
        // state loses seq 10, 11, 12
        if seq % 2 == 0 && !(10..=12).contains(&(seq / 2)) {
            r.record(
                "srs/0/state",
                &state(seq / 2),
                seq * 10 * MS + 1,
                seq * 10 * MS,
                seq / 2,
            )
            .unwrap();
        }
    }
    let hb = bytes_of(&Heartbeat::zeroed());
    r.record("srs/heartbeat", &hb, 5, 5, 1).unwrap();
    let (stats, w) = r.finish().unwrap();
    assert_eq!(stats.len(), 3);
    w.into_inner()
}

#[test]
fn round_trip_through_the_mcap_reader() {
    let file = recorded();
    let mut tel = 0;
    let mut st = 0;
    for m in mcap::MessageStream::new(&file).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.data[..4], CDR_HEADER);
        assert_eq!(m.channel.message_encoding, "cdr");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        match m.channel.topic.as_str() {
            "srs/0/telemetry" => {
                tel += 1;
                assert_eq!(m.data[4..], telemetry(m.sequence as u64)[..]);
                assert_eq!(m.publish_time, m.sequence as u64 * 10 * MS);
                assert_eq!(schema.name, "srs_msgs/msg/Telemetry");
                assert_eq!(
                    m.channel.metadata["type_name"],
                    srs_msgs::type_name_of::<srs_msgs::Telemetry>()
                );
                assert!(m.channel.metadata["type_name"].starts_with("srs::Telemetry/v1-"));
                assert_eq!(m.channel.metadata["layout_version"], "1");
                assert_eq!(m.channel.metadata["snake"], "0");
            }
            "srs/0/state" => {
                st += 1;
                assert_eq!(m.data[4..], state(m.sequence as u64)[..]);
            }
            "srs/heartbeat" => assert_eq!(m.data.len(), 4 + size_of::<Heartbeat>()),
            t => panic!("unexpected channel {t}"),
        }
    }
    assert_eq!((tel, st), (100, 47));

    let summary = Summary::read(&file).unwrap().unwrap();
    assert_eq!(summary.channels.len(), 3);
    assert_eq!(summary.stats.as_ref().unwrap().message_count, 148);

    let info = inspect(&file).unwrap();
    assert!(
        info.complete && info.stopped.is_none(),
        "{:?}",
        info.stopped
    );
    let meta = info.recorder().unwrap();
    assert_eq!(meta["srs/0/state.messages"], "47");
    assert_eq!(meta["srs/0/state.gaps"], "1");
    assert_eq!(meta["srs/0/state.lost"], "3");
    assert_eq!(meta["srs/0/telemetry.gaps"], "0");
    let s = &info.channels["srs/0/state"].stats;
    assert_eq!((s.messages, s.gaps, s.lost), (47, 1, 3));
    assert_eq!(info.channels["srs/0/telemetry"].stats.messages, 100);
    assert_eq!(info.start_ns, 5);
    assert_eq!(info.end_ns, 1000 * MS + 1);
}

#[test]
fn a_killed_writer_leaves_its_closed_chunks_readable() {
    let disk = Shared::default();
    let mut r = Recorder::with_options(disk.clone(), RecorderOptions::default()).unwrap();
    // 2.5 s at 100 Hz; a chunk closes at least once a second of log time
    for seq in 1..=250 {
        telemetry_at(&mut r, seq, seq * 10 * MS);
    }
    let killed = disk.snapshot();
    let info = inspect(&killed).unwrap();
    let n = info.channels["srs/0/telemetry"].stats.messages;
    assert!((199..=250).contains(&n), "{n} messages survive");
    let (at, why) = info.stopped.clone().unwrap();
    assert!(at > 8 && at < killed.len() as u64, "{at} {why}");
    assert!(!info.complete && info.recorder().is_none());

    // an idle writer's chunk is closed by tick
    r.tick(251 * 10 * MS + 1_000 * MS).unwrap();
    let info = inspect(&disk.snapshot()).unwrap();
    assert_eq!(info.channels["srs/0/telemetry"].stats.messages, 250);
}

#[test]
fn a_file_cut_anywhere_reads_up_to_its_last_closed_chunk() {
    let disk = Shared::default();
    let opts = RecorderOptions {
        chunk_size: 4096,
        ..RecorderOptions::default()
    };
    let mut r = Recorder::with_options(disk.clone(), opts).unwrap();
    for seq in 1..=300 {
        telemetry_at(&mut r, seq, seq * MS);
    }
    drop(r.finish().unwrap());
    let file = disk.snapshot();
    let mut last = 0;
    for cut in (9..file.len()).step_by(97) {
        let info = inspect(&file[..cut]).unwrap();
        let n = info
            .channels
            .get("srs/0/telemetry")
            .map_or(0, |c| c.stats.messages);
        assert!(n >= last, "cut at {cut}: {n} < {last}");
        assert_eq!(
            info.channels
                .get("srs/0/telemetry")
                .map_or(0, |c| c.stats.gaps),
            0
        );
        assert!(info.stopped.is_some(), "cut at {cut}");
        last = n;
    }
    assert!(last > 250, "{last}");
    assert!(inspect(b"not an mcap file").is_err());
}

#[test]
fn heartbeats_of_many_processes_are_numbered_per_pid() {
    let mut r = Recorder::new(Cursor::new(Vec::new())).unwrap();
    for seq in 1..=20 {
        for pid in [100, 200, 300] {
            // pid 300 loses seq 7 and 8
            if pid == 300 && (7..=8).contains(&seq) {
                continue;
            }
            let mut hb = Heartbeat::zeroed();
            hb.pid = pid;
            hb.header.seq = seq;
            r.record("srs/heartbeat", &bytes_of(&hb), seq * MS, seq * MS, seq)
                .unwrap();
        }
    }
    let (stats, w) = r.finish().unwrap();
    assert_eq!((stats[0].gaps, stats[0].lost, stats[0].resets), (1, 2, 0));
    let info = inspect(&w.into_inner()).unwrap();
    let s = &info.channels["srs/heartbeat"].stats;
    assert_eq!((s.messages, s.gaps, s.lost, s.resets), (58, 1, 2, 0));
}

#[test]
fn extra_channels_keep_their_encoding_schema_and_order() {
    let mut r = Recorder::new(Cursor::new(Vec::new())).unwrap();
    let schema = br#"{"type":"object"}"#;
    r.add_extra_channel("srs/health", "json", "srs.Health", "jsonschema", schema)
        .unwrap();
    r.add_extra_channel("srs/health", "json", "srs.Health", "jsonschema", schema)
        .unwrap();
    telemetry_at(&mut r, 1, 5 * MS);
    for i in 0..3u64 {
        r.record_extra(
            "srs/health",
            format!("{{\"n\":{i}}}").as_bytes(),
            (10 + i) * MS,
        )
        .unwrap();
    }
    assert!(matches!(
        r.record_extra("srs/nothing", b"{}", 20 * MS),
        Err(crate::RecordError::UnknownService(_))
    ));
    let (stats, w) = r.finish().unwrap();
    assert_eq!(stats.len(), 1, "extra channels are not srs services");
    let bytes = w.into_inner();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "srs/health")
        .collect();
    assert_eq!(msgs.len(), 3);
    let ch = &msgs[0].channel;
    assert_eq!(ch.message_encoding, "json");
    let sch = ch.schema.as_ref().unwrap();
    assert_eq!(
        (sch.name.as_str(), sch.encoding.as_str()),
        ("srs.Health", "jsonschema")
    );
    assert_eq!(&sch.data[..], schema);
    assert_eq!(
        msgs.iter()
            .map(|m| (m.sequence, m.log_time))
            .collect::<Vec<_>>(),
        [(1, 10 * MS), (2, 11 * MS), (3, 12 * MS)]
    );
    assert_eq!(&msgs[2].data[..], b"{\"n\":2}");
    let info = inspect(&bytes).unwrap();
    let h = &info.channels["srs/health"];
    assert_eq!((h.stats.messages, h.stats.gaps, h.stats.resets), (3, 0, 0));
}
