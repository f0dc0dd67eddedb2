//! Digi's documented frames, and the decoder's handling of each kind of bad input.

use srs_wire::xbee::{BROADCAST64, MAX_FRAME_DATA, UNKNOWN16, checksum};
use srs_wire::{
    Decoder, DecoderStats, EncodeError, Frame, Mode, ParseError, ReceivePacket, Rx16,
    TransmitRequest, TransmitStatus, Tx16, Tx16Status,
};

/// Digi's 0x10 example, mode 1.
const TX_MODE1: [u8; 26] = [
    0x7E, 0x00, 0x16, 0x10, 0x01, 0x00, 0x13, 0xA2, 0x00, 0x40, 0x0A, 0x01, 0x27, 0xFF, 0xFE, 0x00,
    0x00, 0x54, 0x78, 0x44, 0x61, 0x74, 0x61, 0x30, 0x41, 0x13,
];
/// The same in mode 2: the 0x13 in the address and the 0x13 checksum become 7D 33.
const TX_MODE2: [u8; 28] = [
    0x7E, 0x00, 0x16, 0x10, 0x01, 0x00, 0x7D, 0x33, 0xA2, 0x00, 0x40, 0x0A, 0x01, 0x27, 0xFF, 0xFE,
    0x00, 0x00, 0x54, 0x78, 0x44, 0x61, 0x74, 0x61, 0x30, 0x41, 0x7D, 0x33,
];
/// Digi's 0x90 example (no byte needs escaping... except the 0x13 of the address in mode 2).
const RX_MODE1: [u8; 22] = [
    0x7E, 0x00, 0x12, 0x90, 0x00, 0x13, 0xA2, 0x00, 0x41, 0xAE, 0xB5, 0x4E, 0xFF, 0xFE, 0xC1, 0x54,
    0x78, 0x44, 0x61, 0x74, 0x61, 0xC4,
];

fn tx_example() -> Frame<'static> {
    Frame::TransmitRequest(TransmitRequest {
        frame_id: 0x01,
        dest64: 0x0013_A200_400A_0127,
        dest16: UNKNOWN16,
        radius: 0,
        options: 0,
        data: b"TxData0A",
    })
}

fn rx_example() -> Frame<'static> {
    Frame::ReceivePacket(ReceivePacket {
        src64: 0x0013_A200_41AE_B54E,
        src16: 0xFFFE,
        options: 0xC1,
        data: b"TxData",
    })
}

fn encode(frame: &Frame<'_>, mode: Mode) -> Vec<u8> {
    let mut buf = [0u8; 512];
    let n = frame.encode(mode, &mut buf).expect("encodes");
    assert_eq!(n, frame.encoded_len(mode));
    buf[..n].to_vec()
}

/// Every frame the decoder yields, owned, with its stats.
fn decode_all(mode: Mode, bytes: &[u8]) -> (Vec<String>, DecoderStats) {
    let mut dec = Decoder::new(mode);
    let mut out = Vec::new();
    dec.push_slice(bytes, |f| out.push(format!("{f:?}")));
    (out, *dec.stats())
}

fn decode_one_by_one(mode: Mode, bytes: &[u8]) -> Vec<String> {
    let mut dec = Decoder::new(mode);
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(f) = dec.push(b) {
            out.push(format!("{f:?}"));
        }
    }
    while let Some(f) = dec.poll() {
        out.push(format!("{f:?}"));
    }
    out
}

#[test]
fn digi_transmit_request_mode1_encodes_and_decodes() {
    assert_eq!(encode(&tx_example(), Mode::Unescaped), TX_MODE1);
    let (frames, stats) = decode_all(Mode::Unescaped, &TX_MODE1);
    assert_eq!(frames, [format!("{:?}", tx_example())]);
    assert_eq!(stats.frames_ok, 1);
}

#[test]
fn digi_transmit_request_mode2_escapes_both_0x13() {
    assert_eq!(encode(&tx_example(), Mode::Escaped), TX_MODE2);
    let (frames, stats) = decode_all(Mode::Escaped, &TX_MODE2);
    assert_eq!(frames, [format!("{:?}", tx_example())]);
    assert_eq!(
        stats,
        DecoderStats {
            frames_ok: 1,
            ..Default::default()
        }
    );
}

#[test]
fn digi_receive_packet_decodes_in_both_modes() {
    assert_eq!(encode(&rx_example(), Mode::Unescaped), RX_MODE1);
    let (frames, _) = decode_all(Mode::Unescaped, &RX_MODE1);
    assert_eq!(frames, [format!("{:?}", rx_example())]);
    let escaped = encode(&rx_example(), Mode::Escaped);
    assert_eq!(
        escaped.len(),
        RX_MODE1.len() + 1,
        "only the 0x13 of the address escapes"
    );
    let (frames, _) = decode_all(Mode::Escaped, &escaped);
    assert_eq!(frames, [format!("{:?}", rx_example())]);
    let Frame::ReceivePacket(r) = rx_example() else {
        unreachable!()
    };
    assert_eq!(r.data, b"TxData");
}

#[test]
fn digi_escaping_example() {
    let frame = Frame::Other {
        frame_type: 0x23,
        data: &[0x11],
    };
    assert_eq!(
        encode(&frame, Mode::Unescaped),
        [0x7E, 0x00, 0x02, 0x23, 0x11, 0xCB]
    );
    assert_eq!(
        encode(&frame, Mode::Escaped),
        [0x7E, 0x00, 0x02, 0x23, 0x7D, 0x31, 0xCB]
    );
    let (frames, stats) = decode_all(Mode::Escaped, &[0x7E, 0x00, 0x02, 0x23, 0x7D, 0x31, 0xCB]);
    assert_eq!(frames, [format!("{frame:?}")]);
    assert_eq!(stats.unknown_type, 1);
    assert_eq!(stats.frames_ok, 0);
}

#[test]
fn checksum_of_digi_examples() {
    assert_eq!(checksum(&TX_MODE1[3..25]), 0x13);
    assert_eq!(checksum(&RX_MODE1[3..21]), 0xC4);
}

#[test]
fn other_frame_types_round_trip() {
    let frames = [
        Frame::TransmitStatus(TransmitStatus {
            frame_id: 0x47,
            dest16: 0x7D84,
            retries: 0,
            delivery: 0,
            discovery: 1,
        }),
        Frame::Tx16(Tx16 {
            frame_id: 1,
            dest16: 0x1234,
            options: 0,
            data: &[0x7E, 0x7D, 0x11, 0x13],
        }),
        Frame::Rx16(Rx16 {
            src16: 0x5678,
            rssi: 0x28,
            options: 2,
            data: b"hi",
        }),
        Frame::TransmitRequest(TransmitRequest {
            frame_id: 0,
            dest64: BROADCAST64,
            dest16: 0xFFFE,
            radius: 0,
            options: 0,
            data: &[],
        }),
    ];
    for mode in [Mode::Unescaped, Mode::Escaped] {
        for f in &frames {
            let bytes = encode(f, mode);
            assert_eq!(
                decode_all(mode, &bytes).0,
                [format!("{f:?}")],
                "{mode:?} {f:?}"
            );
        }
    }
    let Frame::Rx16(r) = frames[2] else {
        unreachable!()
    };
    assert_eq!(r.rssi_dbm(), -40);
    let Frame::TransmitStatus(s) = frames[0] else {
        unreachable!()
    };
    assert!(s.delivered());
}

#[test]
fn encoder_reports_a_short_buffer() {
    let mut buf = [0u8; 27];
    assert_eq!(
        tx_example().encode(Mode::Escaped, &mut buf),
        Err(EncodeError::BufferTooSmall {
            needed: 28,
            available: 27
        })
    );
    assert_eq!(
        tx_example().encode(Mode::Escaped, &mut []),
        Err(EncodeError::BufferTooSmall {
            needed: 28,
            available: 0
        })
    );
    let big = [0u8; MAX_FRAME_DATA];
    let f = Frame::Tx16(Tx16 {
        frame_id: 0,
        dest16: 0,
        options: 0,
        data: &big,
    });
    let mut out = [0u8; 600];
    let err = f.encode(Mode::Unescaped, &mut out).unwrap_err();
    assert_eq!(
        err,
        EncodeError::FrameTooLong {
            len: MAX_FRAME_DATA + 5,
            max: MAX_FRAME_DATA
        }
    );
    assert!(err.to_string().contains("exceeds"), "{err}");
    assert!(
        EncodeError::BufferTooSmall {
            needed: 28,
            available: 27
        }
        .to_string()
        .contains("needs 28 bytes")
    );
}

#[test]
fn garbage_between_frames_is_counted_and_skipped() {
    let mut bytes = vec![0x00, 0x11, 0x55];
    bytes.extend_from_slice(&TX_MODE2);
    bytes.extend_from_slice(&[0xAA, 0xBB]);
    bytes.extend_from_slice(&TX_MODE2);
    let (frames, stats) = decode_all(Mode::Escaped, &bytes);
    assert_eq!(frames.len(), 2);
    assert_eq!(stats.garbage_bytes, 5);
    assert_eq!(stats.frames_ok, 2);
}

#[test]
fn mode2_truncated_frame_is_dropped_and_the_next_kept() {
    let mut bytes = TX_MODE2[..15].to_vec();
    bytes.extend_from_slice(&TX_MODE2);
    let (frames, stats) = decode_all(Mode::Escaped, &bytes);
    assert_eq!(frames, [format!("{:?}", tx_example())]);
    assert_eq!(stats.truncated, 1);
    // An escape marker followed by a start delimiter is a cut, not a bad escape.
    let mut bytes = TX_MODE2[..6].to_vec();
    bytes.push(0x7D);
    bytes.extend_from_slice(&TX_MODE2);
    let (frames, stats) = decode_all(Mode::Escaped, &bytes);
    assert_eq!(frames.len(), 1);
    assert_eq!(stats.truncated, 1);
    assert_eq!(stats.bad_escape, 0);
}

#[test]
fn mode1_truncated_frame_is_rescanned_and_the_next_found() {
    // The cut frame claims 22 bytes and swallows the start of the next; its checksum fails,
    // the rescan finds the next 0x7E.
    let mut bytes = TX_MODE1[..10].to_vec();
    bytes.extend_from_slice(&TX_MODE1);
    bytes.extend_from_slice(&RX_MODE1);
    let (frames, stats) = decode_all(Mode::Unescaped, &bytes);
    assert_eq!(
        frames,
        [format!("{:?}", tx_example()), format!("{:?}", rx_example())]
    );
    assert_eq!(stats.bad_checksum, 1);
    assert_eq!(decode_one_by_one(Mode::Unescaped, &bytes), frames);
}

#[test]
fn mode1_rescan_finds_several_frames_inside_a_long_bad_one() {
    // A start and a length of 100 followed by three short frames: all three are inside the bogus
    // frame's length and come out of the rescan.
    let status = Frame::TransmitStatus(TransmitStatus {
        frame_id: 1,
        dest16: 2,
        retries: 3,
        delivery: 0,
        discovery: 0,
    });
    let one = encode(&status, Mode::Unescaped);
    let mut bytes = vec![0x7E, 0x00, 100];
    for _ in 0..3 {
        bytes.extend_from_slice(&one);
    }
    bytes.extend(std::iter::repeat_n(0x42, 100));
    let (frames, stats) = decode_all(Mode::Unescaped, &bytes);
    assert_eq!(frames.len(), 3, "{stats:?}");
    assert_eq!(stats.bad_checksum, 1);
    assert_eq!(decode_one_by_one(Mode::Unescaped, &bytes).len(), 3);
}

#[test]
fn bad_checksum_is_counted() {
    for (mode, good) in [
        (Mode::Unescaped, &TX_MODE1[..]),
        (Mode::Escaped, &TX_MODE2[..]),
    ] {
        let mut bytes = good.to_vec();
        bytes[18] ^= 0x01; // a data byte
        bytes.extend_from_slice(good);
        let (frames, stats) = decode_all(mode, &bytes);
        assert_eq!(frames.len(), 1, "{mode:?}");
        assert_eq!(stats.bad_checksum, 1, "{mode:?}");
    }
}

#[test]
fn oversize_length_is_counted() {
    for mode in [Mode::Unescaped, Mode::Escaped] {
        let mut bytes = vec![0x7E, 0x12, 0x34, 1, 2, 3];
        bytes.extend_from_slice(&TX_MODE1);
        let good = encode(&tx_example(), mode);
        let mut bytes2 = vec![0x7E, 0xFF, 0xFF];
        bytes2.extend_from_slice(&good);
        for b in [&bytes, &bytes2] {
            let (frames, stats) = decode_all(mode, b);
            assert_eq!(stats.oversize, 1, "{mode:?}");
            assert_eq!(frames.len(), 1, "{mode:?}");
        }
    }
}

#[test]
fn bad_escape_is_counted() {
    // 7D 41 would decode to 0x61, which is never escaped.
    let mut bytes = vec![0x7E, 0x00, 0x02, 0x23, 0x7D, 0x41, 0x00];
    bytes.extend_from_slice(&TX_MODE2);
    let (frames, stats) = decode_all(Mode::Escaped, &bytes);
    assert_eq!(frames.len(), 1);
    assert_eq!(stats.bad_escape, 1);
    assert_eq!(stats.garbage_bytes, 1, "the byte after the bad escape");
}

#[test]
fn malformed_and_empty_frames_are_dropped() {
    // 0x10 with only 3 bytes of frame data, checksum good.
    let body = [0x10, 0x01, 0x02];
    let mut bytes = vec![0x7E, 0x00, 0x03];
    bytes.extend_from_slice(&body);
    bytes.push(checksum(&body));
    // Length 0: checksum 0xFF.
    bytes.extend_from_slice(&[0x7E, 0x00, 0x00, 0xFF]);
    bytes.extend_from_slice(&TX_MODE1);
    let (frames, stats) = decode_all(Mode::Unescaped, &bytes);
    assert_eq!(frames.len(), 1);
    assert_eq!(stats.malformed, 2);
    assert_eq!(stats.dropped(), 2);
    assert_eq!(
        Frame::parse(&body),
        Err(ParseError::BadLength {
            frame_type: 0x10,
            len: 3,
            expected: 14
        })
    );
    assert_eq!(Frame::parse(&[]), Err(ParseError::Empty));
    // 0x8B has a fixed size.
    assert!(matches!(
        Frame::parse(&[0x8B, 1, 2, 3, 4, 5, 6, 7]),
        Err(ParseError::BadLength { .. })
    ));
    assert!(ParseError::Empty.to_string().contains("length 0"));
}

#[test]
fn feed_stops_after_each_frame() {
    let mut bytes = TX_MODE2.to_vec();
    bytes.extend_from_slice(&TX_MODE2);
    let mut dec = Decoder::new(Mode::Escaped);
    let mut input = &bytes[..];
    assert!(dec.feed(&mut input).is_some());
    assert_eq!(input.len(), TX_MODE2.len());
    assert!(dec.feed(&mut input).is_some());
    assert!(input.is_empty());
    assert!(dec.feed(&mut input).is_none());
    assert!(!dec.is_busy());
    dec.push_slice(&TX_MODE2[..5], |_| panic!("incomplete"));
    assert!(dec.is_busy());
    dec.reset();
    assert!(!dec.is_busy());
    assert_eq!(dec.stats().frames_ok, 2);
}

#[test]
fn rf_data_and_frame_type() {
    assert_eq!(tx_example().rf_data(), Some(&b"TxData0A"[..]));
    assert_eq!(tx_example().frame_type(), 0x10);
    assert_eq!(rx_example().frame_type(), 0x90);
    assert_eq!(tx_example().frame_data_len(), 22);
    assert_eq!(Frame::max_wire_len(22, Mode::Unescaped), 26);
    assert!(Frame::max_wire_len(22, Mode::Escaped) >= TX_MODE2.len());
}

/// Digi's 0x89 TX Status example (XBee 802.15.4 user guide): frame id 1, status 0 (success).
const TX16_STATUS_SUCCESS: [u8; 7] = [0x7E, 0x00, 0x03, 0x89, 0x01, 0x00, 0x75];

fn tx16_status(frame_id: u8, status: u8) -> Frame<'static> {
    Frame::Tx16Status(Tx16Status { frame_id, status })
}

#[test]
fn digi_tx16_status_encodes_and_decodes_in_both_modes() {
    let f = tx16_status(0x01, Tx16Status::SUCCESS);
    assert_eq!(checksum(&TX16_STATUS_SUCCESS[3..6]), 0x75);
    for mode in [Mode::Unescaped, Mode::Escaped] {
        // Nothing in it needs escaping: the same bytes in mode 2.
        assert_eq!(encode(&f, mode), TX16_STATUS_SUCCESS, "{mode:?}");
        let (frames, stats) = decode_all(mode, &TX16_STATUS_SUCCESS);
        assert_eq!(frames, [format!("{f:?}")], "{mode:?}");
        assert_eq!(stats.frames_ok, 1);
        assert_eq!(stats.dropped(), 0);
    }
    let Frame::Tx16Status(s) = f else {
        unreachable!()
    };
    assert!(s.delivered());
    assert_eq!(s.status_name(), "success");
    assert_eq!(f.frame_type(), 0x89);
    assert_eq!(f.rf_data(), None);
    assert_eq!(f.frame_data_len(), 3);
}

#[test]
fn tx16_statuses_of_the_802_15_4_guide() {
    // Status byte 1 no ACK, 2 CCA failure, 3 purged; checksum 0xFF - (0x89 + id + status).
    let cases: [(u8, [u8; 7], &str); 3] = [
        (
            1,
            [0x7E, 0x00, 0x03, 0x89, 0x01, 0x01, 0x74],
            "no ACK received",
        ),
        (2, [0x7E, 0x00, 0x03, 0x89, 0x01, 0x02, 0x73], "CCA failure"),
        (3, [0x7E, 0x00, 0x03, 0x89, 0x01, 0x03, 0x72], "purged"),
    ];
    for (status, wire, name) in cases {
        let f = tx16_status(0x01, status);
        assert_eq!(encode(&f, Mode::Unescaped), wire);
        let mut dec = Decoder::new(Mode::Unescaped);
        let mut got = None;
        dec.push_slice(&wire, |f| {
            if let Frame::Tx16Status(s) = f {
                got = Some(s);
            }
        });
        let s = got.expect("a 0x89");
        assert_eq!((s.frame_id, s.status), (1, status));
        assert!(!s.delivered(), "{name}");
        assert_eq!(s.status_name(), name);
    }
    assert_eq!(
        Tx16Status {
            frame_id: 1,
            status: 0x21
        }
        .status_name(),
        "other status"
    );
}

#[test]
fn tx16_status_escapes_its_frame_id_and_checksum_in_mode2() {
    // Frame id 0x13 (XOFF): 0x89 + 0x13 + 0x01 = 0x9D, checksum 0x62.
    let f = tx16_status(0x13, 0x01);
    assert_eq!(
        encode(&f, Mode::Unescaped),
        [0x7E, 0x00, 0x03, 0x89, 0x13, 0x01, 0x62]
    );
    let escaped = [0x7E, 0x00, 0x03, 0x89, 0x7D, 0x33, 0x01, 0x62];
    assert_eq!(encode(&f, Mode::Escaped), escaped);
    assert_eq!(decode_all(Mode::Escaped, &escaped).0, [format!("{f:?}")]);
    // Frame id 0xF8, success: the checksum is 0x7E itself, sent as 7D 5E.
    let f = tx16_status(0xF8, 0x00);
    let escaped = [0x7E, 0x00, 0x03, 0x89, 0xF8, 0x00, 0x7D, 0x5E];
    assert_eq!(encode(&f, Mode::Escaped), escaped);
    let (frames, stats) = decode_all(Mode::Escaped, &escaped);
    assert_eq!(frames, [format!("{f:?}")]);
    assert_eq!(stats.frames_ok, 1);
}

#[test]
fn tx16_status_has_a_fixed_size() {
    for data in [&[0x89u8, 1][..], &[0x89, 1, 0, 0]] {
        assert_eq!(
            Frame::parse(data),
            Err(ParseError::BadLength {
                frame_type: 0x89,
                len: data.len(),
                expected: 3
            })
        );
    }
    // A good checksum around a short 0x89 is counted malformed, and the next frame is kept.
    let body = [0x89, 0x01];
    let mut bytes = vec![0x7E, 0x00, 0x02];
    bytes.extend_from_slice(&body);
    bytes.push(checksum(&body));
    bytes.extend_from_slice(&TX16_STATUS_SUCCESS);
    let (frames, stats) = decode_all(Mode::Unescaped, &bytes);
    assert_eq!(frames.len(), 1);
    assert_eq!((stats.malformed, stats.frames_ok), (1, 1));
}
