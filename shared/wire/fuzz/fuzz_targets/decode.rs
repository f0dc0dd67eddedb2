//! Any bytes into the frame decoder (both modes, whole and byte by byte) and into the payload
//! decoders: nothing may panic, and whatever decodes must re-encode to the same value.
//! Run with `cargo +nightly fuzz run decode` from shared/wire.

#![no_main]

use libfuzzer_sys::fuzz_target;
use srs_wire::{CommandPayload, Decoder, LinkPayload, Mode, TelemetryPayload};

fn check_payload(bytes: &[u8]) {
    let mut buf = [0u8; 256];
    if let Ok(p) = LinkPayload::decode(bytes) {
        let n = p.encode(&mut buf).expect("a decoded payload re-encodes");
        assert_eq!(LinkPayload::decode(&buf[..n]).as_ref(), Ok(&p));
    }
    let _ = CommandPayload::decode(bytes);
    let _ = TelemetryPayload::decode(bytes);
}

fuzz_target!(|data: &[u8]| {
    for mode in [Mode::Unescaped, Mode::Escaped] {
        let mut whole = Decoder::new(mode);
        let mut count = 0u64;
        whole.push_slice(data, |frame| {
            count += 1;
            if let Some(rf) = frame.rf_data() {
                check_payload(rf);
            }
            let mut out = [0u8; 600];
            let n = frame
                .encode(mode, &mut out)
                .expect("a decoded frame re-encodes");
            let mut again = Decoder::new(mode);
            let mut same = false;
            again.push_slice(&out[..n], |f| same = f == frame);
            assert!(same, "a decoded frame decodes again to itself");
        });
        let s = whole.stats();
        assert_eq!(s.frames_ok + s.unknown_type, count);

        let mut bytewise = Decoder::new(mode);
        let mut count2 = 0u64;
        for &b in data {
            if bytewise.push(b).is_some() {
                count2 += 1;
            }
        }
        while bytewise.poll().is_some() {
            count2 += 1;
        }
        assert_eq!(count, count2, "slice and byte-by-byte feeding agree");
    }
    check_payload(data);
});
