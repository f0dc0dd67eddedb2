//! AT command frames (0x08, 0x88, 0x17, 0x97) against the example frames of Digi's user guides:
//! each encodes to the documented bytes and decodes back, in API mode 1 and 2.

use srs_wire::xbee::checksum;
use srs_wire::{
    AtCommand, AtResponse, Decoder, Frame, Mode, RemoteAtRequest, RemoteAtResponse, at_status,
    at_status_code, at_status_name, at_value_u64,
};

fn encode(frame: &Frame<'_>, mode: Mode) -> Vec<u8> {
    let mut buf = [0u8; 256];
    let n = frame.encode(mode, &mut buf).expect("encodes");
    buf[..n].to_vec()
}

/// The frames the decoder yields, as Debug text, and how many it dropped.
fn decode(mode: Mode, bytes: &[u8]) -> (Vec<String>, u64) {
    let mut dec = Decoder::new(mode);
    let mut out = Vec::new();
    dec.push_slice(bytes, |f| out.push(format!("{f:?}")));
    (out, dec.stats().dropped())
}

/// Encodes to `wire` (mode 1) and decodes `wire` back to the same frame; the checksum byte is the
/// documented one, recomputed.
fn golden(frame: Frame<'_>, wire: &[u8]) {
    let n = wire.len();
    assert_eq!(
        checksum(&wire[3..n - 1]),
        wire[n - 1],
        "checksum of {wire:02X?}"
    );
    assert_eq!(encode(&frame, Mode::Unescaped), wire);
    assert_eq!(
        decode(Mode::Unescaped, wire),
        (vec![format!("{frame:?}")], 0)
    );
    // Mode 2: whatever the escaping, it decodes to the same frame.
    let escaped = encode(&frame, Mode::Escaped);
    assert_eq!(
        decode(Mode::Escaped, &escaped),
        (vec![format!("{frame:?}")], 0)
    );
}

#[test]
fn local_at_command_examples() {
    // XBee-PRO 900HP guide: query NH, frame id 0x52.
    golden(
        Frame::AtCommand(AtCommand {
            frame_id: 0x52,
            command: *b"NH",
            parameter: &[],
        }),
        &[0x7E, 0x00, 0x04, 0x08, 0x52, 0x4E, 0x48, 0x0F],
    );
    // XBee 3 Zigbee guide: set BD to 0x04B0.
    golden(
        Frame::AtCommand(AtCommand {
            frame_id: 0x01,
            command: *b"BD",
            parameter: &[0x04, 0xB0],
        }),
        &[0x7E, 0x00, 0x06, 0x08, 0x01, 0x42, 0x44, 0x04, 0xB0, 0xBC],
    );
}

#[test]
fn local_at_response_examples() {
    // XBee SX 868 guide: NI set, OK, no data; TP queried, 0xFFFE (−2 °C).
    let set = AtResponse {
        frame_id: 0x01,
        command: *b"NI",
        status: at_status::OK,
        data: &[],
    };
    assert!(set.ok());
    golden(
        Frame::AtResponse(set),
        &[0x7E, 0x00, 0x05, 0x88, 0x01, 0x4E, 0x49, 0x00, 0xDF],
    );
    let tp = AtResponse {
        frame_id: 0x01,
        command: *b"TP",
        status: at_status::OK,
        data: &[0xFF, 0xFE],
    };
    assert_eq!(at_value_u64(tp.data), Some(0xFFFE));
    golden(
        Frame::AtResponse(tp),
        &[
            0x7E, 0x00, 0x07, 0x88, 0x01, 0x54, 0x50, 0x00, 0xFF, 0xFE, 0xD5,
        ],
    );
}

#[test]
fn remote_at_request_examples() {
    // XBee-PRO 900HP guide: BH = 1 on 0013A200 40401122, applied at once.
    let bh = Frame::RemoteAtRequest(RemoteAtRequest {
        frame_id: 0x01,
        dest64: 0x0013_A200_4040_1122,
        dest16: 0xFFFE,
        options: srs_wire::xbee::REMOTE_APPLY_CHANGES,
        command: *b"BH",
        parameter: &[0x01],
    });
    let wire = [
        0x7E, 0x00, 0x10, 0x17, 0x01, 0x00, 0x13, 0xA2, 0x00, 0x40, 0x40, 0x11, 0x22, 0xFF, 0xFE,
        0x02, 0x42, 0x48, 0x01, 0xF5,
    ];
    golden(bh, &wire);
    // In mode 2 the address's 0x13 and 0x11 go out escaped.
    assert_eq!(
        encode(&bh, Mode::Escaped),
        [
            0x7E, 0x00, 0x10, 0x17, 0x01, 0x00, 0x7D, 0x33, 0xA2, 0x00, 0x40, 0x40, 0x7D, 0x31,
            0x22, 0xFF, 0xFE, 0x02, 0x42, 0x48, 0x01, 0xF5
        ]
    );
    // XBee SX 868 guide: NI = "Remote" on 0013A200 12345678.
    golden(
        Frame::RemoteAtRequest(RemoteAtRequest {
            frame_id: 0x27,
            dest64: 0x0013_A200_1234_5678,
            dest16: 0xFFFE,
            options: 0x02,
            command: *b"NI",
            parameter: b"Remote",
        }),
        &[
            0x7E, 0x00, 0x15, 0x17, 0x27, 0x00, 0x13, 0xA2, 0x00, 0x12, 0x34, 0x56, 0x78, 0xFF,
            0xFE, 0x02, 0x4E, 0x49, 0x52, 0x65, 0x6D, 0x6F, 0x74, 0x65, 0xF6,
        ],
    );
}

#[test]
fn remote_at_response_examples() {
    let resp = |a16, cmd: [u8; 2], status, data: &'static [u8]| RemoteAtResponse {
        frame_id: 0x27,
        src64: 0x0013_A200_1234_5678,
        src16: a16,
        command: cmd,
        status,
        data,
    };
    // XBee SX 868 guide. Its reserved field 0x127E puts a raw 0x7E inside a mode-1 frame.
    let ni = resp(0x127E, *b"NI", at_status::OK, &[]);
    assert!(ni.ok());
    golden(
        Frame::RemoteAtResponse(ni),
        &[
            0x7E, 0x00, 0x0F, 0x97, 0x27, 0x00, 0x13, 0xA2, 0x00, 0x12, 0x34, 0x56, 0x78, 0x12,
            0x7E, 0x4E, 0x49, 0x00, 0x51,
        ],
    );
    let failed = resp(0xFFFE, *b"ID", at_status::TX_FAILURE, &[]);
    assert!(!failed.ok());
    assert_eq!(at_status_name(failed.status), "transmission failure");
    golden(
        Frame::RemoteAtResponse(failed),
        &[
            0x7E, 0x00, 0x0F, 0x97, 0x27, 0x00, 0x13, 0xA2, 0x00, 0x12, 0x34, 0x56, 0x78, 0xFF,
            0xFE, 0x49, 0x44, 0x04, 0xEA,
        ],
    );
    let tp = resp(0xFFFE, *b"TP", at_status::OK, &[0x00, 0x2F]);
    assert_eq!(at_value_u64(tp.data), Some(0x2F));
    golden(
        Frame::RemoteAtResponse(tp),
        &[
            0x7E, 0x00, 0x11, 0x97, 0x27, 0x00, 0x13, 0xA2, 0x00, 0x12, 0x34, 0x56, 0x78, 0xFF,
            0xFE, 0x54, 0x50, 0x00, 0x00, 0x2F, 0xA8,
        ],
    );
}

#[test]
fn status_flags_and_values() {
    // 802.15.4 firmware may set 0x80 (remote) and 0x40 (RSSI invalid) over the code.
    assert_eq!(at_status_code(0xC0), at_status::OK);
    assert_eq!(at_status_name(0x82), "invalid command");
    assert_eq!(at_status_name(0x09), "other status");
    assert_eq!(at_value_u64(&[]), None);
    assert_eq!(at_value_u64(&[0; 9]), None);
    assert_eq!(at_value_u64(&[0x00, 0x00, 0x33, 0x32]), Some(0x3332));
}

#[test]
fn short_at_frames_are_malformed_and_the_next_frame_is_kept() {
    // A 0x88 needs frame id, command and status; a 0x97 fifteen bytes.
    let mut wire = Vec::new();
    for data in [&[0x88u8, 0x01, 0x4E, 0x49][..], &[0x97, 0x27, 0x00, 0x13]] {
        wire.push(0x7E);
        wire.extend((data.len() as u16).to_be_bytes());
        wire.extend(data);
        wire.push(checksum(data));
    }
    wire.extend([0x7E, 0x00, 0x04, 0x08, 0x52, 0x4E, 0x48, 0x0F]);
    let mut dec = Decoder::new(Mode::Unescaped);
    let mut n = 0;
    dec.push_slice(&wire, |f| {
        assert!(matches!(f, Frame::AtCommand(_)), "{f:?}");
        n += 1;
    });
    assert_eq!((n, dec.stats().malformed), (1, 2));
}
