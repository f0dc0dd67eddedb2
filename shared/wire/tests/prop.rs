//! Property tests: round trips of every frame type in both modes, valid frames survive noise,
//! no input panics.

use proptest::prelude::*;
use srs_wire::xbee::frame_type;
use srs_wire::{
    AtCommand, AtResponse, Decoder, Frame, Mode, ReceivePacket, RemoteAtRequest, RemoteAtResponse,
    Rx16, TransmitRequest, TransmitStatus, Tx16, Tx16Status,
};

/// An owned frame, so expected and decoded frames can be compared after the decoder moved on.
#[derive(Debug, Clone, PartialEq)]
enum Owned {
    Tx {
        id: u8,
        d64: u64,
        d16: u16,
        radius: u8,
        opt: u8,
        data: Vec<u8>,
    },
    Rx {
        s64: u64,
        s16: u16,
        opt: u8,
        data: Vec<u8>,
    },
    Status {
        id: u8,
        d16: u16,
        retries: u8,
        delivery: u8,
        discovery: u8,
    },
    Tx16 {
        id: u8,
        d16: u16,
        opt: u8,
        data: Vec<u8>,
    },
    Tx16Status {
        id: u8,
        status: u8,
    },
    Rx16 {
        s16: u16,
        rssi: u8,
        opt: u8,
        data: Vec<u8>,
    },
    AtCmd {
        id: u8,
        cmd: [u8; 2],
        data: Vec<u8>,
    },
    AtResp {
        id: u8,
        cmd: [u8; 2],
        status: u8,
        data: Vec<u8>,
    },
    RemoteReq {
        id: u8,
        a64: u64,
        a16: u16,
        opt: u8,
        cmd: [u8; 2],
        data: Vec<u8>,
    },
    RemoteResp {
        id: u8,
        a64: u64,
        a16: u16,
        cmd: [u8; 2],
        status: u8,
        data: Vec<u8>,
    },
    Other {
        ty: u8,
        data: Vec<u8>,
    },
}

impl Owned {
    fn frame(&self) -> Frame<'_> {
        match self {
            Owned::Tx {
                id,
                d64,
                d16,
                radius,
                opt,
                data,
            } => Frame::TransmitRequest(TransmitRequest {
                frame_id: *id,
                dest64: *d64,
                dest16: *d16,
                radius: *radius,
                options: *opt,
                data,
            }),
            Owned::Rx {
                s64,
                s16,
                opt,
                data,
            } => Frame::ReceivePacket(ReceivePacket {
                src64: *s64,
                src16: *s16,
                options: *opt,
                data,
            }),
            Owned::Status {
                id,
                d16,
                retries,
                delivery,
                discovery,
            } => Frame::TransmitStatus(TransmitStatus {
                frame_id: *id,
                dest16: *d16,
                retries: *retries,
                delivery: *delivery,
                discovery: *discovery,
            }),
            Owned::Tx16 { id, d16, opt, data } => Frame::Tx16(Tx16 {
                frame_id: *id,
                dest16: *d16,
                options: *opt,
                data,
            }),
            Owned::Tx16Status { id, status } => Frame::Tx16Status(Tx16Status {
                frame_id: *id,
                status: *status,
            }),
            Owned::Rx16 {
                s16,
                rssi,
                opt,
                data,
            } => Frame::Rx16(Rx16 {
                src16: *s16,
                rssi: *rssi,
                options: *opt,
                data,
            }),
            Owned::AtCmd { id, cmd, data } => Frame::AtCommand(AtCommand {
                frame_id: *id,
                command: *cmd,
                parameter: data,
            }),
            Owned::AtResp {
                id,
                cmd,
                status,
                data,
            } => Frame::AtResponse(AtResponse {
                frame_id: *id,
                command: *cmd,
                status: *status,
                data,
            }),
            Owned::RemoteReq {
                id,
                a64,
                a16,
                opt,
                cmd,
                data,
            } => Frame::RemoteAtRequest(RemoteAtRequest {
                frame_id: *id,
                dest64: *a64,
                dest16: *a16,
                options: *opt,
                command: *cmd,
                parameter: data,
            }),
            Owned::RemoteResp {
                id,
                a64,
                a16,
                cmd,
                status,
                data,
            } => Frame::RemoteAtResponse(RemoteAtResponse {
                frame_id: *id,
                src64: *a64,
                src16: *a16,
                command: *cmd,
                status: *status,
                data,
            }),
            Owned::Other { ty, data } => Frame::Other {
                frame_type: *ty,
                data,
            },
        }
    }

    fn of(f: &Frame<'_>) -> Self {
        match *f {
            Frame::TransmitRequest(t) => Owned::Tx {
                id: t.frame_id,
                d64: t.dest64,
                d16: t.dest16,
                radius: t.radius,
                opt: t.options,
                data: t.data.to_vec(),
            },
            Frame::ReceivePacket(r) => Owned::Rx {
                s64: r.src64,
                s16: r.src16,
                opt: r.options,
                data: r.data.to_vec(),
            },
            Frame::TransmitStatus(s) => Owned::Status {
                id: s.frame_id,
                d16: s.dest16,
                retries: s.retries,
                delivery: s.delivery,
                discovery: s.discovery,
            },
            Frame::Tx16(t) => Owned::Tx16 {
                id: t.frame_id,
                d16: t.dest16,
                opt: t.options,
                data: t.data.to_vec(),
            },
            Frame::Tx16Status(s) => Owned::Tx16Status {
                id: s.frame_id,
                status: s.status,
            },
            Frame::Rx16(r) => Owned::Rx16 {
                s16: r.src16,
                rssi: r.rssi,
                opt: r.options,
                data: r.data.to_vec(),
            },
            Frame::AtCommand(a) => Owned::AtCmd {
                id: a.frame_id,
                cmd: a.command,
                data: a.parameter.to_vec(),
            },
            Frame::AtResponse(a) => Owned::AtResp {
                id: a.frame_id,
                cmd: a.command,
                status: a.status,
                data: a.data.to_vec(),
            },
            Frame::RemoteAtRequest(r) => Owned::RemoteReq {
                id: r.frame_id,
                a64: r.dest64,
                a16: r.dest16,
                opt: r.options,
                cmd: r.command,
                data: r.parameter.to_vec(),
            },
            Frame::RemoteAtResponse(r) => Owned::RemoteResp {
                id: r.frame_id,
                a64: r.src64,
                a16: r.src16,
                cmd: r.command,
                status: r.status,
                data: r.data.to_vec(),
            },
            Frame::Other { frame_type, data } => Owned::Other {
                ty: frame_type,
                data: data.to_vec(),
            },
        }
    }

    fn encode(&self, mode: Mode) -> Vec<u8> {
        let mut buf = vec![0u8; 300];
        let n = self.frame().encode(mode, &mut buf).expect("fits");
        buf.truncate(n);
        buf
    }
}

/// Bytes biased to the ones framing cares about.
fn byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        6 => any::<u8>(),
        1 => Just(0x7E),
        1 => Just(0x7D),
        1 => Just(0x11),
        1 => Just(0x13),
    ]
}

fn data() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(byte(), 0..=100)
}

fn wide() -> impl Strategy<Value = u64> {
    prop_oneof![any::<u64>(), Just(0x7E7E_7D7D_1111_1313)]
}

fn frame() -> impl Strategy<Value = Owned> {
    let known = [
        frame_type::TRANSMIT_REQUEST,
        frame_type::RECEIVE_PACKET,
        frame_type::TRANSMIT_STATUS,
        frame_type::TX16,
        frame_type::TX16_STATUS,
        frame_type::RX16,
        frame_type::AT_COMMAND,
        frame_type::AT_RESPONSE,
        frame_type::REMOTE_AT_REQUEST,
        frame_type::REMOTE_AT_RESPONSE,
    ];
    prop_oneof![
        (byte(), wide(), any::<u16>(), byte(), byte(), data()).prop_map(
            |(id, d64, d16, radius, opt, data)| Owned::Tx {
                id,
                d64,
                d16,
                radius,
                opt,
                data
            }
        ),
        (wide(), any::<u16>(), byte(), data()).prop_map(|(s64, s16, opt, data)| Owned::Rx {
            s64,
            s16,
            opt,
            data
        }),
        (byte(), any::<u16>(), byte(), byte(), byte()).prop_map(
            |(id, d16, retries, delivery, discovery)| Owned::Status {
                id,
                d16,
                retries,
                delivery,
                discovery
            }
        ),
        (byte(), any::<u16>(), byte(), data()).prop_map(|(id, d16, opt, data)| Owned::Tx16 {
            id,
            d16,
            opt,
            data
        }),
        (byte(), byte()).prop_map(|(id, status)| Owned::Tx16Status { id, status }),
        (any::<u16>(), byte(), byte(), data()).prop_map(|(s16, rssi, opt, data)| Owned::Rx16 {
            s16,
            rssi,
            opt,
            data
        }),
        (byte(), [byte(), byte()], data()).prop_map(|(id, cmd, data)| Owned::AtCmd {
            id,
            cmd,
            data
        }),
        (byte(), [byte(), byte()], byte(), data()).prop_map(|(id, cmd, status, data)| {
            Owned::AtResp {
                id,
                cmd,
                status,
                data,
            }
        }),
        (
            byte(),
            wide(),
            any::<u16>(),
            byte(),
            [byte(), byte()],
            data()
        )
            .prop_map(|(id, a64, a16, opt, cmd, data)| Owned::RemoteReq {
                id,
                a64,
                a16,
                opt,
                cmd,
                data
            }),
        (
            byte(),
            wide(),
            any::<u16>(),
            [byte(), byte()],
            byte(),
            data()
        )
            .prop_map(|(id, a64, a16, cmd, status, data)| Owned::RemoteResp {
                id,
                a64,
                a16,
                cmd,
                status,
                data
            }),
        (
            byte().prop_filter("not a parsed type", move |t| !known.contains(t)),
            data()
        )
            .prop_map(|(ty, data)| Owned::Other { ty, data }),
    ]
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![Just(Mode::Unescaped), Just(Mode::Escaped)]
}

fn decode_slice(mode: Mode, bytes: &[u8]) -> (Vec<Owned>, Decoder) {
    let mut dec = Decoder::new(mode);
    let mut out = Vec::new();
    dec.push_slice(bytes, |f| out.push(Owned::of(&f)));
    (out, dec)
}

fn decode_bytewise(mode: Mode, bytes: &[u8]) -> Vec<Owned> {
    let mut dec = Decoder::new(mode);
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(f) = dec.push(b) {
            out.push(Owned::of(&f));
        }
    }
    while let Some(f) = dec.poll() {
        out.push(Owned::of(&f));
    }
    out
}

/// `want` appears in `got` in order (noise may add frames of its own).
fn is_subsequence(want: &[Owned], got: &[Owned]) -> bool {
    let mut it = got.iter();
    want.iter().all(|w| it.any(|g| g == w))
}

proptest! {
    // 512 by default; PROPTEST_CASES raises it for a longer soak.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(512),
        ..ProptestConfig::default()
    })]

    #[test]
    fn every_frame_type_round_trips(f in frame(), mode in mode()) {
        let bytes = f.encode(mode);
        prop_assert_eq!(bytes.len(), f.frame().encoded_len(mode));
        prop_assert!(bytes.len() <= Frame::max_wire_len(f.frame().frame_data_len(), mode));
        if mode == Mode::Escaped {
            prop_assert!(!bytes[1..].contains(&0x7E), "no raw start delimiter inside");
            prop_assert!(!bytes.contains(&0x11) && !bytes.contains(&0x13));
        }
        let (got, dec) = decode_slice(mode, &bytes);
        prop_assert_eq!(&got, &vec![f.clone()]);
        prop_assert_eq!(decode_bytewise(mode, &bytes), vec![f.clone()]);
        let s = dec.stats();
        prop_assert_eq!(s.frames_ok + s.unknown_type, 1);
        prop_assert_eq!(s.dropped() + s.garbage_bytes, 0);
    }

    #[test]
    fn streams_of_frames_round_trip(frames in prop::collection::vec(frame(), 0..8), mode in mode()) {
        let bytes: Vec<u8> = frames.iter().flat_map(|f| f.encode(mode)).collect();
        prop_assert_eq!(&decode_slice(mode, &bytes).0, &frames);
        prop_assert_eq!(&decode_bytewise(mode, &bytes), &frames);
    }

    /// Mode 2: arbitrary noise — including 0x7E, escapes and cut-off frames — between frames
    /// never costs a valid frame.
    #[test]
    fn mode2_noise_never_loses_a_frame(
        parts in prop::collection::vec(
            (prop::collection::vec(byte(), 0..40), frame(), any::<prop::sample::Index>()),
            1..6,
        ),
    ) {
        let mut bytes = Vec::new();
        let mut want = Vec::new();
        for (noise, f, cut) in &parts {
            bytes.extend_from_slice(noise);
            // A cut-off copy of some frame too.
            let enc = f.encode(Mode::Escaped);
            bytes.extend_from_slice(&enc[..cut.index(enc.len())]);
            bytes.extend_from_slice(&enc);
            want.push(f.clone());
        }
        let (got, _) = decode_slice(Mode::Escaped, &bytes);
        prop_assert!(is_subsequence(&want, &got), "want {:?}\ngot {:?}", want, got);
        let got = decode_bytewise(Mode::Escaped, &bytes);
        prop_assert!(is_subsequence(&want, &got));
    }

    /// Mode 1: a 0x7E can be data, so noise containing one may legitimately hide a frame (its
    /// bogus length can swallow it with a chance checksum); noise without one never does.
    #[test]
    fn mode1_noise_without_start_never_loses_a_frame(
        parts in prop::collection::vec(
            (prop::collection::vec(any::<u8>().prop_filter("no start", |b| *b != 0x7E), 0..40), frame()),
            1..6,
        ),
    ) {
        let mut bytes = Vec::new();
        let mut want = Vec::new();
        for (noise, f) in &parts {
            bytes.extend_from_slice(noise);
            bytes.extend_from_slice(&f.encode(Mode::Unescaped));
            want.push(f.clone());
        }
        let (got, dec) = decode_slice(Mode::Unescaped, &bytes);
        prop_assert_eq!(&got, &want);
        let noise: usize = parts.iter().map(|(n, _)| n.len()).sum();
        prop_assert_eq!(dec.stats().garbage_bytes, noise as u64);
    }

    /// Any byte stream: no panic, and the counters agree with what came out.
    #[test]
    fn any_stream_never_panics(
        bytes in prop::collection::vec(byte(), 0..2000),
        mode in mode(),
    ) {
        let (got, dec) = decode_slice(mode, &bytes);
        let s = dec.stats();
        prop_assert_eq!(s.frames_ok + s.unknown_type, got.len() as u64);
        prop_assert_eq!(decode_bytewise(mode, &bytes), got);
    }

    /// Valid streams with bytes flipped, dropped or duplicated: no panic, and frames that come
    /// out re-encode to bytes with a good checksum (so the decoder never invents a frame).
    #[test]
    fn corrupted_streams_never_panic(
        frames in prop::collection::vec(frame(), 1..6),
        edits in prop::collection::vec((any::<prop::sample::Index>(), 0u8..3, any::<u8>()), 0..10),
        mode in mode(),
    ) {
        let mut bytes: Vec<u8> = frames.iter().flat_map(|f| f.encode(mode)).collect();
        for (at, op, v) in edits {
            if bytes.is_empty() { break; }
            let i = at.index(bytes.len());
            match op {
                0 => bytes[i] ^= v | 1,
                1 => { bytes.remove(i); }
                _ => { let b = bytes[i]; bytes.insert(i, b); }
            }
        }
        let (got, _) = decode_slice(mode, &bytes);
        for f in &got {
            let enc = f.encode(Mode::Unescaped);
            let sum = enc[3..].iter().fold(0u8, |s, &b| s.wrapping_add(b));
            prop_assert_eq!(sum, 0xFF);
        }
    }

    #[test]
    fn parse_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        if let Ok(f) = Frame::parse(&bytes) {
            prop_assert_eq!(f.frame_data_len(), bytes.len());
            prop_assert_eq!(f.frame_type(), bytes[0]);
        }
    }
}
