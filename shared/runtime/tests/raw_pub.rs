//! Raw publishers (`srs replay`): exact bytes and header out, the event service woken, the live
//! publishers of a service counted.

mod common;

use common::PrefixGuard;
use srs_runtime::msgs::{Message, Telemetry, Topic, TopicName};
use srs_runtime::{
    CommonArgs, RawSendError, Shell, Sub, WaitMode, live_publishers, open_node, open_raw_pub,
    payload_bytes,
};
use std::time::{Duration, Instant};

#[test]
fn a_raw_sample_arrives_byte_for_byte_and_wakes_an_event_subscriber() {
    let guard = PrefixGuard::new("rawpub");
    let a = CommonArgs {
        prefix: guard.0.clone(),
        wait: WaitMode::Event,
        ..CommonArgs::default()
    };
    let mut shell = Shell::new("test", "rawpub", &a).unwrap();
    let mut sub = shell.subscriber::<Telemetry>().unwrap();
    let node = open_node(&guard.0, "replay").unwrap();
    let name = TopicName::parse("srs/0/telemetry", 0).unwrap();
    assert_eq!(live_publishers(&node, name).unwrap(), 0);
    let mut raw = open_raw_pub(&node, name).unwrap();
    assert_eq!(live_publishers(&node, name).unwrap(), 1);
    assert_eq!(raw.subscribers(), 1);

    let mut t = Telemetry::new(0, 4).unwrap();
    t.header.seq = 41;
    t.header.stamp_ns = 7_000;
    t.header.origin_ns = 6_000;
    t.angle[2] = 0.25;
    let bytes = payload_bytes(&t).to_vec();
    raw.send(&bytes).unwrap();
    let short = raw.send(&bytes[..10]);
    assert!(matches!(
        short,
        Err(RawSendError::WrongSize { got: 10, .. })
    ));

    // the shell's event loop wakes for it (the raw publisher notified), and the bytes are equal
    let start = Instant::now();
    let mut got = None;
    shell
        .run(|_| {
            if let Some(m) = sub.recv()? {
                got = Some(m);
                return Ok(srs_runtime::Flow::Stop);
            }
            if start.elapsed() > Duration::from_secs(5) {
                return Ok(srs_runtime::Flow::Stop);
            }
            Ok(srs_runtime::Flow::Continue)
        })
        .unwrap();
    let m = got.expect("the raw sample");
    assert_eq!(payload_bytes(&m), &bytes[..]);
    assert_eq!(
        (m.header.seq, m.header.stamp_ns, m.header.origin_ns),
        (41, 7_000, 6_000)
    );
    assert_eq!(Telemetry::TOPIC, Topic::Telemetry);
    drop((sub, raw));
    let mut plain = Sub::<Telemetry>::open(&node, 0).unwrap();
    assert!(plain.recv().unwrap().is_none());
    drop((plain, node));
}
