//! Codec, mapping, clock and session tests. The hand-built datagrams are written field by field
//! from the NatNet SDK's layouts (not by the `natnet` crate's encoder), so they check the
//! decoder against the protocol rather than against itself.

use crate::client::{Action, Client, ClientError, Health, Note, TimeBase};
use crate::clock::{ClockSync, ticks_to_ns};
use crate::codec::{self, Inbound, ParsePolicy, Version};
use crate::config::{AxesConfig, AxisMap, ConfigError, MocapConfig, Points, Source, Transport};
use crate::mapping::{Gap, MapError, Mapping};
use crate::server::{Dest, NatNetServer, SceneSnake, ServerSetup, Shot};
use proptest::prelude::*;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};

pub(crate) const V3_0: Version = Version::new(3, 0, 0, 0);
pub(crate) const V3_1: Version = Version::new(3, 1, 0, 0);
pub(crate) const V4_0: Version = Version::new(4, 0, 0, 0);
pub(crate) const V4_1: Version = Version::new(4, 1, 0, 0);
const MS: u64 = 1_000_000;

/// Little-endian field writer for hand-built datagrams.
#[derive(Default)]
struct W(Vec<u8>);

impl W {
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32s(&mut self, v: &[f32]) -> &mut Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn cstr(&mut self, s: &str) -> &mut Self {
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
        self
    }
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    /// A section: count, then (4.1) its byte size, then the body.
    fn section(&mut self, count: i32, sized: bool, body: &W) -> &mut Self {
        self.i32(count);
        if sized {
            self.i32(body.0.len() as i32);
        }
        self.bytes(&body.0)
    }
    fn datagram(&self, id: u16) -> Vec<u8> {
        let mut d = Vec::new();
        d.extend_from_slice(&id.to_le_bytes());
        d.extend_from_slice(&(self.0.len() as u16).to_le_bytes());
        d.extend_from_slice(&self.0);
        d
    }
}

/// A frame by hand: marker set "snake0" (3 markers), one unlabeled marker, rigid body 17,
/// labeled marker (17 << 16) | 1, timing. NatNet SDK 4.1 `PacketClient.cpp` field order.
fn hand_frame(v: Version) -> Vec<u8> {
    let sized = v.at_least(4, 1);
    let mut w = W::default();
    w.i32(4242);
    let mut sets = W::default();
    sets.cstr("snake0").i32(3).f32s(&[
        1.0, 0.02, -0.5, //
        0.9, 0.02, -0.5, //
        0.8, 0.02, -0.5,
    ]);
    w.section(1, sized, &sets);
    let mut unlabeled = W::default();
    unlabeled.f32s(&[5.0, 0.0, 5.0]);
    w.section(1, sized, &unlabeled);
    let mut bodies = W::default();
    bodies
        .i32(17)
        .f32s(&[0.9, 0.02, -0.5])
        .f32s(&[0.0, 0.0, 0.0, 1.0])
        .f32s(&[0.0003])
        .u16(1);
    w.section(1, sized, &bodies);
    w.section(0, sized, &W::default()); // skeletons
    if sized {
        w.section(0, sized, &W::default()); // assets (4.1)
    }
    let mut labeled = W::default();
    labeled
        .i32((17 << 16) | 1)
        .f32s(&[1.0, 0.02, -0.5])
        .f32s(&[0.014])
        .u16(0x08)
        .f32s(&[0.0002]);
    w.section(1, sized, &labeled);
    w.section(0, sized, &W::default()); // force plates
    w.section(0, sized, &W::default()); // devices
    w.u32(0x0102_0304).u32(5); // timecode, subframe
    w.f64(12.5); // timestamp, s
    w.u64(125_000_000).u64(125_010_000).u64(125_020_000); // mid-exposure, received, transmit
    if sized {
        w.u32(0).u32(0); // precision timestamp
    }
    w.u16(0); // params
    w.i32(0); // end of data
    w.datagram(7)
}

fn hand_server_info(version: Version, multicast: bool) -> Vec<u8> {
    let mut w = W::default();
    let mut name = [0u8; 256];
    name[..6].copy_from_slice(b"Motive");
    w.bytes(&name)
        .bytes(&[3, 1, 2, 1])
        .bytes(&version.to_bytes())
        .u64(10_000_000)
        .u16(1511)
        .bytes(&[u8::from(multicast)])
        .bytes(&[239, 255, 42, 99]);
    w.datagram(1)
}

/// MODELDEF by hand: marker set "snake0" (a, b, c) and rigid body "body17" (id 17, 2 markers).
fn hand_modeldef(v: Version) -> Vec<u8> {
    let sized = v.at_least(4, 1);
    let mut set = W::default();
    set.cstr("snake0").i32(3).cstr("a").cstr("b").cstr("c");
    let mut body = W::default();
    body.cstr("body17").i32(17).i32(-1).f32s(&[0.0; 3]).i32(2);
    body.f32s(&[0.05, 0.0, 0.0, -0.05, 0.0, 0.0]).i32(0).i32(0);
    if v.at_least(4, 0) {
        body.cstr("head").cstr("tail");
    }
    let mut w = W::default();
    w.i32(2);
    for (ty, b) in [(0, &set), (1, &body)] {
        w.i32(ty);
        if sized {
            w.i32(b.0.len() as i32);
        }
        w.bytes(&b.0);
    }
    w.datagram(5)
}

#[test]
fn hand_built_frames_decode_in_3_1_and_4_1() {
    for v in [V3_1, V4_1] {
        let d = hand_frame(v);
        let Inbound::Frame(f) = codec::decode(&d, Some(v), ParsePolicy::Strict).unwrap() else {
            panic!("not a frame");
        };
        assert_eq!(f.frame_number, 4242, "{v}");
        assert_eq!(f.marker_sets.len(), 1);
        assert_eq!(f.marker_sets[0].name, "snake0");
        assert_eq!(f.marker_sets[0].markers[2], [0.8, 0.02, -0.5]);
        assert_eq!(f.other_markers, vec![[5.0, 0.0, 5.0]]);
        assert_eq!(f.rigid_bodies[0].id, 17);
        assert!(f.rigid_bodies[0].tracking_valid());
        assert_eq!(f.labeled_markers[0].id, (17 << 16) | 1);
        assert_eq!(f.labeled_markers[0].params, 0x08);
        assert_eq!(f.timing.timecode, 0x0102_0304);
        assert_eq!(f.timing.timestamp, 12.5);
        assert_eq!(f.timing.camera_mid_exposure, 125_000_000);
        assert_eq!(f.timing.transmit, 125_020_000);
        // The other layout does not fit these bytes: the version matters and is not guessed.
        let other = if v == V3_1 { V4_1 } else { V3_1 };
        assert!(codec::decode(&d, Some(other), ParsePolicy::Strict).is_err());
    }
}

#[test]
fn hand_built_server_info_and_modeldef_decode() {
    let Inbound::ServerInfo(i) =
        codec::decode(&hand_server_info(V4_1, true), None, ParsePolicy::Strict).unwrap()
    else {
        panic!("not SERVERINFO");
    };
    assert_eq!(i.application_name, "Motive");
    assert_eq!(i.protocol_version, V4_1);
    assert_eq!(i.high_res_clock_frequency, 10_000_000);
    assert!(i.connection.multicast);
    assert_eq!(i.multicast_group(), Ipv4Addr::new(239, 255, 42, 99));
    for v in [V3_1, V4_0, V4_1] {
        let Inbound::ModelDef(m) =
            codec::decode(&hand_modeldef(v), Some(v), ParsePolicy::Strict).unwrap()
        else {
            panic!("not MODELDEF");
        };
        let codec::DataSet::RigidBody(b) = &m.datasets[1] else {
            panic!("no rigid body");
        };
        let mk = codec::rigid_body_markers(b, v).unwrap();
        assert_eq!(mk.offsets, vec![[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]], "{v}");
        assert_eq!(mk.labels, vec![0, 0]);
        let names: &[&str] = if v.at_least(4, 0) {
            &["head", "tail"]
        } else {
            &[]
        };
        assert_eq!(mk.names, names);
        assert_eq!(
            codec::rigid_body_tail(&mk, v),
            b.tail,
            "{v}: tail re-encodes"
        );
    }
}

#[test]
fn frames_before_the_version_are_refused_clearly() {
    let e = codec::decode(&hand_frame(V4_1), None, ParsePolicy::Compatible).unwrap_err();
    assert!(e.to_string().contains("NAT_FRAMEOFDATA"), "{e}");
    let e = codec::decode(&[7, 0], Some(V4_1), ParsePolicy::Compatible).unwrap_err();
    assert_eq!(
        e.to_string(),
        "datagram of 2 bytes is shorter than the 4-byte NatNet header"
    );
    let mut cut = hand_frame(V4_1);
    cut.truncate(40);
    let e = codec::decode(&cut, Some(V4_1), ParsePolicy::Compatible).unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("NAT_FRAMEOFDATA (id 7) of 40 bytes, NatNet 4.1.0.0"),
        "{s}"
    );
}

#[test]
fn versions_parse_and_unsupported_ones_are_named() {
    assert_eq!(codec::parse_version("4.1").unwrap(), V4_1);
    assert_eq!(codec::parse_version("3.0.0.0").unwrap(), V3_0);
    let e = codec::parse_version("2.10").unwrap_err().to_string();
    assert!(
        e.contains("not supported") && e.contains("3.0, 3.1, 4.0, 4.1"),
        "{e}"
    );
    assert!(codec::parse_version("four").is_err());
    let e = codec::parse_version("4.1.x").unwrap_err();
    assert_eq!(
        e,
        codec::VersionError::Number {
            text: "4.1.x".into(),
            part: "x".into()
        }
    );
    assert!(e.to_string().contains("\"x\""));
}

pub(crate) fn world_points(n: usize, x0: f64) -> Vec<[f64; 2]> {
    // Head first along +x, a slight wave.
    (0..n)
        .map(|i| [x0 - 0.07 * i as f64, 0.6 + 0.01 * (i as f64).sin()])
        .collect()
}

pub(crate) fn scene() -> Vec<SceneSnake> {
    vec![
        SceneSnake {
            id: 0,
            modules: 4,
            module_length_m: 0.1,
        },
        SceneSnake {
            id: 3,
            modules: 2,
            module_length_m: 0.1,
        },
    ]
}

pub(crate) fn shot<'a>(number: i32, t: f64, snakes: &'a [&'a [[f64; 2]]]) -> Shot<'a> {
    let ns = (t * 1e9) as u64;
    Shot {
        number,
        timestamp_s: t,
        capture_ns: ns,
        transmit_ns: ns + MS,
        snakes,
    }
}

#[test]
fn server_frames_round_trip_in_every_version() {
    let a = world_points(8, 1.0);
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    for v in codec::SUPPORTED {
        let server = NatNetServer::new(ServerSetup::unicast(v), scene()).unwrap();
        let frame = server.frame(&shot(9, 1.5, &snakes)).unwrap();
        let d = frame.to_datagram(v).unwrap();
        let Inbound::Frame(back) = codec::decode(&d, Some(v), ParsePolicy::Strict).unwrap() else {
            panic!("not a frame");
        };
        assert_eq!(*back, frame, "{v}");
        let model = server.model(v);
        let md = model.to_datagram(v).unwrap();
        let Inbound::ModelDef(m) = codec::decode(&md, Some(v), ParsePolicy::Strict).unwrap() else {
            panic!("not MODELDEF");
        };
        assert_eq!(m, model, "{v}");
        // Each snake's points come back head to tail in the world, from the marker set and
        // from the per-module rigid bodies' labeled markers alike.
        let axes = AxisMap::motive_y_up();
        for cfg in [marker_set_cfg(), rigid_cfg(Points::Markers)] {
            let map = Mapping::resolve(&cfg.snakes, &m, v).unwrap();
            let got = map.extract(&back, &axes);
            for ((id, pts), want) in got.into_iter().zip([&a, &b]) {
                let pts = pts.unwrap_or_else(|g| panic!("{v} snake {id}: {g}"));
                assert_eq!(pts.len(), want.len());
                for (p, q) in pts.iter().zip(want.iter()) {
                    assert!(
                        (p[0] - q[0]).abs() < 1e-6 && (p[1] - q[1]).abs() < 1e-6,
                        "{v}"
                    );
                }
            }
        }
        // Pivots: the module midpoints.
        let map = Mapping::resolve(&rigid_cfg(Points::Pivot).snakes, &m, v).unwrap();
        let (_, pivots) = &map.extract(&back, &axes)[0];
        let p = pivots.as_ref().unwrap();
        assert_eq!(p.len(), 4);
        assert!((p[0][0] - (a[0][0] + a[1][0]) / 2.0).abs() < 1e-6);
    }
}

fn marker_set_cfg() -> MocapConfig {
    MocapConfig::from_toml(
        r#"
[server]
address = "127.0.0.1"
[[snake]]
id = 0
source = "marker_set"
name = "snake0"
[[snake]]
id = 3
source = "marker_set"
name = "snake3"
"#,
    )
    .unwrap()
}

fn rigid_cfg(points: Points) -> MocapConfig {
    let p = match points {
        Points::Markers => "markers",
        Points::Pivot => "pivot",
    };
    MocapConfig::from_toml(&format!(
        r#"
[server]
address = "127.0.0.1"
[[snake]]
id = 0
source = "rigid_bodies"
bodies = ["snake0_m1", "snake0_m2", "snake0_m3", "snake0_m4"]
points = "{p}"
[[snake]]
id = 3
source = "rigid_bodies"
bodies = ["snake3_m1", "snake3_m2"]
points = "{p}"
"#
    ))
    .unwrap()
}

#[test]
fn configs_name_what_is_wrong() {
    let base = "[server]\naddress = \"10.0.0.2\"\n[[snake]]\nid = 0\nsource = \"marker_set\"\nname = \"s\"\n";
    let ok = MocapConfig::from_toml(base).unwrap();
    assert_eq!(ok.server.command_port, 1510);
    assert_eq!(ok.server.data_port, 1511);
    assert_eq!(ok.server.transport, Transport::Auto);
    assert_eq!(ok.snakes[0].source, Source::MarkerSet);
    let bad = |text: &str, want: &str| {
        let e = MocapConfig::from_toml(text).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} lacks {want:?}");
    };
    bad(&base.replace("10.0.0.2", "10.0.0"), "address");
    bad(&base.replace("10.0.0.2", "0.0.0.0"), "server.address");
    bad(&format!("{base}[axes]\ny = \"-q\"\n"), "axes.y");
    bad(&format!("{base}[axes]\ny = \"+x\"\n"), "same mocap axis");
    bad(&format!("{base}[axes]\ny = \"+z\"\n"), "mirrored");
    bad(&format!("{base}[axes]\nscale = 0\n"), "axes.scale");
    bad(&base.replace("name = \"s\"", ""), "snake[0].name");
    bad(&base.replace("marker_set", "markerset"), "markerset");
    bad(
        &format!("{base}[[snake]]\nid = 0\nsource = \"rigid_bodies\"\nbodies = [\"a\"]\n"),
        "appears twice",
    );
    bad(
        &format!("{base}[[snake]]\nid = 1\nsource = \"rigid_bodies\"\n"),
        "snake[1].bodies",
    );
    bad(
        &base.replace("[server]", "[server]\nbitstream = \"2.9\""),
        "server.bitstream",
    );
    bad(&base.replace("[server]", "[server]\nportt = 3"), "portt");
    bad(
        &format!("{base}[stream]\nsilence_s = -1\n"),
        "stream.silence_s",
    );
    bad(&format!("{base}min_markers = 1\n"), "snake[0].min_markers");
    bad(
        "snake = []\n[server]\naddress = \"127.0.0.1\"\n",
        "at least one",
    );
    assert!(matches!(
        MocapConfig::from_toml("not toml").unwrap_err(),
        ConfigError::Parse(_)
    ));
}

#[test]
fn axes_map_motive_to_the_world_and_back() {
    let y_up = AxisMap::motive_y_up();
    // Motive y up: x right, z towards the viewer; our y is Motive's −z.
    assert_eq!(y_up.to_world([1.0, 0.3, -2.0]), [1.0, 2.0]);
    assert_eq!(y_up.to_mocap([1.0, 2.0], 0.3), [1.0, 0.3, -2.0]);
    assert_eq!(y_up.up_axis(), (1, 1.0));
    let z_up = AxisMap::new(&AxesConfig {
        x: "x".into(),
        y: "y".into(),
        up: "z".into(),
        scale: 0.001,
        origin: [0.5, -0.5],
    })
    .unwrap();
    let w = z_up.to_world([1000.0, 2000.0, 15.0]);
    assert!((w[0] - 1.5).abs() < 1e-12 && (w[1] - 1.5).abs() < 1e-12);
    let back = z_up.to_mocap(w, 0.015);
    assert!((back[0] - 1000.0).abs() < 1e-3 && (back[2] - 15.0).abs() < 1e-3);
}

#[test]
fn model_mismatches_name_what_is_missing() {
    let server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    let model = server.model(V4_1);
    let mut cfg = marker_set_cfg();
    cfg.snakes[0].name = Some("snake9".into());
    let e = Mapping::resolve(&cfg.snakes, &model, V4_1).unwrap_err();
    assert!(matches!(e, MapError::NoMarkerSet { .. }));
    assert!(
        e.to_string().contains("\"snake0\", \"snake3\", \"all\""),
        "{e}"
    );
    let mut cfg = marker_set_cfg();
    cfg.snakes[0].markers = vec!["m1_head".into(), "m9_tail".into()];
    let e = Mapping::resolve(&cfg.snakes, &model, V4_1).unwrap_err();
    assert!(e.to_string().contains("\"m9_tail\""), "{e}");
    let mut cfg = rigid_cfg(Points::Markers);
    cfg.snakes[1].bodies.push("snake3_m7".into());
    let e = Mapping::resolve(&cfg.snakes, &model, V4_1).unwrap_err();
    assert!(e.to_string().contains("no rigid body \"snake3_m7\""), "{e}");
}

#[test]
fn markers_can_be_reordered_and_occluded_ones_left_out() {
    let server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    let model = server.model(V4_1);
    let a = world_points(8, 1.0);
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    let mut frame = server.frame(&shot(1, 0.1, &snakes)).unwrap();
    let axes = AxisMap::motive_y_up();
    let mut cfg = marker_set_cfg();
    cfg.snakes[0].reverse = true;
    cfg.snakes[1].markers = vec!["m2_tail".into(), "m1_head".into()];
    let map = Mapping::resolve(&cfg.snakes, &model, V4_1).unwrap();
    let got = map.extract(&frame, &axes);
    let p0 = got[0].1.as_ref().unwrap();
    assert!((p0[0][0] - a[7][0]).abs() < 1e-6, "reversed: tail first");
    let p1 = got[1].1.as_ref().unwrap();
    assert_eq!(p1.len(), 2);
    assert!((p1[0][0] - b[3][0]).abs() < 1e-6 && (p1[1][0] - b[0][0]).abs() < 1e-6);
    // An occluded marker (NaN, as Motive reports it) costs the frame unless allowed.
    frame.marker_sets[0].markers[3] = [f32::NAN; 3];
    let map = Mapping::resolve(&marker_set_cfg().snakes, &model, V4_1).unwrap();
    let (_, p) = &map.extract(&frame, &axes)[0];
    assert_eq!(
        p.as_ref().unwrap_err(),
        &Gap::Occluded {
            snake: 0,
            visible: 7,
            total: 8,
            needed: 8
        }
    );
    let mut cfg = marker_set_cfg();
    cfg.snakes[0].min_markers = Some(6);
    let map = Mapping::resolve(&cfg.snakes, &model, V4_1).unwrap();
    let (_, p) = &map.extract(&frame, &axes)[0];
    let p = p.as_ref().unwrap();
    assert_eq!(p.len(), 7);
    assert!(
        (p[3][0] - a[4][0]).abs() < 1e-6,
        "order kept around the gap"
    );
    // A labeled marker flagged occluded is left out of a rigid body source.
    frame.labeled_markers[0].params |= 0x01;
    let map = Mapping::resolve(&rigid_cfg(Points::Markers).snakes, &model, V4_1).unwrap();
    let (_, p) = &map.extract(&frame, &axes)[0];
    assert!(matches!(p, Err(Gap::Occluded { visible: 7, .. })));
    // A marker set missing from the frame is a gap that asks for the model again.
    frame.marker_sets.remove(1);
    let map = Mapping::resolve(&marker_set_cfg().snakes, &model, V4_1).unwrap();
    let (_, p) = &map.extract(&frame, &axes)[1];
    assert!(p.as_ref().unwrap_err().model_changed());
}

#[test]
fn clock_offset_is_the_smallest_delay_and_follows_steps() {
    let mut c = ClockSync::new(5.0, 0.25, 10);
    let offset: i128 = 3_000 * MS as i128; // our clock is 3 s ahead
    // Delays 0.2–5 ms, the smallest 0.2 ms.
    for k in 0..600u64 {
        let server = 10_000 * MS + k * 8 * MS;
        let delay = 200_000 + (k * 7919 % 48) * 100_000;
        c.observe(server, (server as i128 + offset + delay as i128) as u64);
    }
    assert_eq!(c.offset(), Some(offset + 200_000));
    assert_eq!(
        c.to_local(20_000 * MS),
        Some((20_000 * MS as i128 + offset + 200_000) as u64)
    );
    // The server clock steps forward 1 s: taken at once.
    let mut last_local = 0;
    for k in 600..610u64 {
        let server = 10_000 * MS + k * 8 * MS + 1_000 * MS;
        last_local = (server as i128 + offset - 1_000 * MS as i128 + 300_000) as u64;
        c.observe(server, last_local);
    }
    assert_eq!(c.offset(), Some(offset - 1_000 * MS as i128 + 300_000));
    // It steps back 2 s (restarted): after 10 late frames the estimate starts over.
    for k in 0..10u64 {
        let local = last_local + (k + 1) * 8 * MS;
        let server = (local as i128 - offset - 1_000 * MS as i128 + 300_000) as u64;
        c.observe(server, local);
    }
    assert_eq!(c.offset(), Some(offset + 1_000 * MS as i128 - 300_000));
    assert_eq!(c.resets(), 1);
    assert_eq!(ticks_to_ns(125_000_000, 10_000_000), Some(12_500_000_000));
    assert_eq!(ticks_to_ns(1, 0), None);
}

const SERVER: SocketAddr = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 1510));
const CLIENT: SocketAddr = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 40000));

/// Client and server talking in memory: every client datagram goes to the server, every
/// reply back. Returns what the client received.
fn exchange(client: &mut Client, server: &mut NatNetServer, now: u64) -> Vec<Note> {
    let mut notes = Vec::new();
    for a in client.poll(now) {
        if let Action::Send(d) = a
            && let Some(reply) = server.on_request(&d, CLIENT, now).unwrap()
        {
            notes.extend(client.on_datagram(&reply, SERVER, now).unwrap().notes);
        }
    }
    notes
}

fn stream_frame(
    server: &mut NatNetServer,
    client: &mut Client,
    number: i32,
    now: u64,
) -> Vec<srs_msgs::MocapFrame> {
    let a = world_points(8, 1.0 + 0.001 * f64::from(number));
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    let mut out = Vec::new();
    let s = Shot {
        number,
        timestamp_s: now as f64 * 1e-9,
        capture_ns: now - 4 * MS,
        transmit_ns: now - MS,
        snakes: &snakes,
    };
    for (dest, d) in server.datagrams(&s, now).unwrap() {
        assert_eq!(dest, Dest::Peer(CLIENT));
        out.extend(client.on_datagram(&d, SERVER, now).unwrap().frames);
    }
    out
}

#[test]
fn session_connects_describes_and_streams() {
    let mut cfg = marker_set_cfg();
    cfg.server.bitstream = Some("3.1".into());
    let mut client = Client::new(cfg, TimeBase::Local).unwrap();
    let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    assert_eq!(client.health(0), Health::Connecting);
    let notes = exchange(&mut client, &mut server, 1_000 * MS);
    assert!(
        matches!(notes[0], Note::Connected { stream_version, multicast: None, .. } if stream_version == V3_1),
        "{notes:?}"
    );
    assert_eq!(client.health(1_000 * MS), Health::Describing);
    let notes = exchange(&mut client, &mut server, 1_001 * MS);
    // Marker sets snake0, snake3, all; six module rigid bodies.
    assert!(
        matches!(notes[..], [Note::Described { datasets: 9 }]),
        "{notes:?}"
    );
    assert_eq!(client.health(1_001 * MS), Health::Waiting);
    // Frames in the requested 3.1 bitstream, on our clock 1 ms after they were sent.
    let mut frames = Vec::new();
    for (k, n) in (1..=20).enumerate() {
        frames.extend(stream_frame(
            &mut server,
            &mut client,
            n,
            1_010 * MS + k as u64 * 8 * MS,
        ));
    }
    assert_eq!(frames.len(), 40, "two snakes × 20 frames");
    assert_eq!(client.health(1_200 * MS), Health::Streaming);
    let f = &frames[38];
    assert_eq!((f.header.snake, f.frame, f.n_markers), (0, 20, 8));
    // Sent 1 ms before arrival, exposed 3 ms before that. The smallest network delay (here
    // always 1 ms) cannot be told from a clock offset, so capture lands 1 ms late.
    assert_eq!(f.capture_ns, 1_010 * MS + 19 * 8 * MS - 3 * MS);
    assert_eq!(f.header.origin_ns, f.capture_ns);
    assert!((f.markers()[0][0] - 1.02).abs() < 1e-6, "head first");
    assert_eq!(client.version(), Some(V3_1));
    // Keep-alives go out in unicast.
    let sent = client.poll(5_000 * MS);
    assert!(sent.contains(&Action::Send(codec::keepalive())), "{sent:?}");
    let s = client.stats();
    assert_eq!(
        (s.frames, s.published, s.dropped, s.malformed),
        (20, 40, 0, 0)
    );
}

fn streaming() -> (Client, NatNetServer) {
    let mut client = Client::new(marker_set_cfg(), TimeBase::Server).unwrap();
    let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    exchange(&mut client, &mut server, MS);
    exchange(&mut client, &mut server, 2 * MS);
    (client, server)
}

#[test]
fn lost_late_and_repeated_frames_are_counted_not_fatal() {
    let (mut client, mut server) = streaming();
    let mut got = 0;
    for n in [1, 2, 5, 4, 5, 6, 3, 10] {
        got += stream_frame(&mut server, &mut client, n, 10 * MS).len();
    }
    let s = client.stats();
    // 1 2 5 6 10 taken; 3 4 late (4 and 3 after 5), one 5 repeated; 3 4 and 7 8 9 never came
    // in order.
    assert_eq!(got, 2 * 5);
    assert_eq!((s.frames, s.out_of_order, s.duplicates), (5, 2, 1));
    assert_eq!(s.dropped, 2 + 3);
    // A big step back is a restarted stream.
    let frames = stream_frame(&mut server, &mut client, 1, 20 * MS);
    assert_eq!(frames.len(), 0, "9 back is late, not a restart");
    assert_eq!(
        stream_frame(&mut server, &mut client, 5000, 21 * MS).len(),
        2
    );
    assert_eq!(stream_frame(&mut server, &mut client, 7, 22 * MS).len(), 2);
    assert_eq!(client.stats().restarts, 1);
    // The server clock is the time base here: capture is mid-exposure as sent.
    let f = stream_frame(&mut server, &mut client, 8, 30 * MS);
    assert_eq!(f[0].capture_ns, 26 * MS);
}

#[test]
fn garbage_and_strangers_cost_only_themselves() {
    let (mut client, mut server) = streaming();
    let good = stream_frame(&mut server, &mut client, 1, 10 * MS);
    assert_eq!(good.len(), 2);
    let mut bad = hand_frame(V4_1);
    bad.truncate(50);
    for d in [
        vec![],
        vec![7],
        bad,
        vec![7, 0, 200, 0, 1, 2, 3],
        codec::datagram(7, &[0xff; 64]),
        codec::datagram(5, &[0xff; 16]),
        codec::datagram(1, &[0; 10]),
    ] {
        let e = client.on_datagram(&d, SERVER, 11 * MS).unwrap_err();
        assert!(matches!(e, ClientError::Decode(_)), "{e}");
    }
    let stranger = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::new(10, 1, 2, 3), 1510));
    let e = client
        .on_datagram(&hand_frame(V4_1), stranger, 11 * MS)
        .unwrap_err();
    assert!(e.to_string().contains("10.1.2.3:1510"), "{e}");
    assert_eq!(stream_frame(&mut server, &mut client, 2, 12 * MS).len(), 2);
    let s = client.stats();
    assert_eq!((s.malformed, s.foreign, s.frames, s.dropped), (7, 1, 2, 0));
}

#[test]
fn a_silent_stream_is_reported_and_the_handshake_starts_again() {
    let (mut client, mut server) = streaming();
    stream_frame(&mut server, &mut client, 1, 10 * MS);
    assert_eq!(client.health(400 * MS), Health::Streaming);
    let Health::Silent(s) = client.health(700 * MS) else {
        panic!("not silent");
    };
    assert!((s - 0.69).abs() < 1e-9);
    let sent = client.poll(700 * MS);
    assert!(
        sent.contains(&Action::Send(codec::connect_request(None))),
        "{sent:?}"
    );
    // The server (restarted: it forgot us) answers; frames restart from 1 and are taken.
    let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    for a in sent {
        if let Action::Send(d) = a
            && let Some(r) = server.on_request(&d, CLIENT, 701 * MS).unwrap()
        {
            client.on_datagram(&r, SERVER, 701 * MS).unwrap();
        }
    }
    exchange(&mut client, &mut server, 702 * MS);
    assert_eq!(stream_frame(&mut server, &mut client, 1, 710 * MS).len(), 2);
    assert_eq!(client.health(720 * MS), Health::Streaming);
    assert_eq!(client.stats().reconnects, 1);
}

#[test]
fn a_model_that_does_not_fit_is_refused_and_asked_again() {
    let mut cfg = marker_set_cfg();
    cfg.snakes[1].name = Some("snake4".into());
    let mut client = Client::new(cfg, TimeBase::Local).unwrap();
    let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    exchange(&mut client, &mut server, MS);
    let mut refused = 0;
    for now in [2 * MS, 1_100 * MS] {
        for a in client.poll(now) {
            if let Action::Send(d) = a
                && let Some(r) = server.on_request(&d, CLIENT, now).unwrap()
                && let Err(ClientError::Model(e)) = client.on_datagram(&r, SERVER, now)
            {
                assert!(e.to_string().contains("snake 3") && e.to_string().contains("\"snake4\""));
                refused += 1;
            }
        }
    }
    assert_eq!(refused, 2, "asked again after retry_s");
    assert_eq!(client.health(1_100 * MS), Health::Describing);
}

#[test]
fn an_unsupported_server_bitstream_is_downgraded_in_unicast() {
    let mut client = Client::new(marker_set_cfg(), TimeBase::Local).unwrap();
    let [Action::Send(connect)] = &client.poll(0)[..] else {
        panic!("no connect");
    };
    assert_eq!(codec::requested_version(connect), None);
    let got = client
        .on_datagram(
            &hand_server_info(Version::new(4, 2, 0, 0), false),
            SERVER,
            MS,
        )
        .unwrap();
    assert!(matches!(got.notes[..], [Note::Downgrading { to, .. }] if to == V4_1));
    let [Action::Send(again)] = &client.poll(MS)[..] else {
        panic!("no second connect");
    };
    assert_eq!(codec::requested_version(again), Some(V4_1));
    // The server takes the request: the stream is 4.1.
    let got = client
        .on_datagram(
            &hand_server_info(Version::new(4, 2, 0, 0), false),
            SERVER,
            2 * MS,
        )
        .unwrap();
    assert!(
        matches!(got.notes[..], [Note::Connected { stream_version, .. }] if stream_version == V4_1)
    );
}

#[test]
fn multicast_follows_the_announcement() {
    let mut client = Client::new(marker_set_cfg(), TimeBase::Local).unwrap();
    client.poll(0);
    client
        .on_datagram(&hand_server_info(V3_1, true), SERVER, MS)
        .unwrap();
    let a = client.poll(MS);
    assert!(a.contains(&Action::JoinMulticast {
        group: Ipv4Addr::new(239, 255, 42, 99),
        port: 1511,
        interface: Ipv4Addr::UNSPECIFIED
    }));
    assert!(
        !a.contains(&Action::Send(codec::keepalive())),
        "no keep-alive in multicast"
    );
    // A multicast server streams its own version: a hand-built 3.1 frame, after the model.
    let got = client.on_datagram(&hand_modeldef(V3_1), SERVER, 2 * MS);
    assert!(got.is_err(), "the hand model has no snake3: refused");
    let mut cfg = marker_set_cfg();
    cfg.snakes.truncate(1);
    cfg.snakes[0].markers = vec!["c".into(), "a".into()];
    let mut client = Client::new(cfg, TimeBase::Server).unwrap();
    client.poll(0);
    client
        .on_datagram(&hand_server_info(V3_1, true), SERVER, MS)
        .unwrap();
    client.poll(MS);
    client
        .on_datagram(&hand_modeldef(V3_1), SERVER, 2 * MS)
        .unwrap();
    let got = client
        .on_datagram(&hand_frame(V3_1), SERVER, 3 * MS)
        .unwrap();
    let m = &got.frames[0];
    assert_eq!(m.markers(), &[[0.8f32 as f64, 0.5], [1.0, 0.5]]);
    assert_eq!(m.capture_ns, 12_500_000_000, "mid-exposure ticks at 10 MHz");
}

#[test]
fn server_answers_requests_and_forgets_silent_clients() {
    let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    let info = server
        .on_request(&codec::connect_request(Some(V3_0)), CLIENT, 0)
        .unwrap()
        .unwrap();
    let Inbound::ServerInfo(i) = codec::decode(&info, None, ParsePolicy::Strict).unwrap() else {
        panic!();
    };
    // Announced as streamed: the 3.0 asked for, not the server's own 4.1.
    assert_eq!((i.protocol_version, i.connection.multicast), (V3_0, false));
    let md = server
        .on_request(&codec::modeldef_request(), CLIENT, 0)
        .unwrap()
        .unwrap();
    assert!(
        codec::decode(&md, Some(V3_0), ParsePolicy::Strict).is_ok(),
        "model in 3.0"
    );
    let unknown = server
        .on_request(&codec::datagram(2, b"TimelinePlay\0"), CLIENT, 0)
        .unwrap();
    assert_eq!(codec::message_id(&unknown.unwrap()).unwrap(), 100);
    let e = server.on_request(&hand_frame(V4_1), CLIENT, 0).unwrap_err();
    assert!(e.to_string().contains("NAT_FRAMEOFDATA"), "{e}");
    assert!(server.on_request(&[1], CLIENT, 0).is_err());
    assert_eq!(
        server
            .on_request(&codec::keepalive(), CLIENT, 5_000 * MS)
            .unwrap(),
        None
    );
    let a = world_points(8, 1.0);
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    assert_eq!(
        server
            .datagrams(&shot(1, 1.0, &snakes), 14_000 * MS)
            .unwrap()
            .len(),
        1
    );
    assert_eq!(
        server
            .datagrams(&shot(2, 1.0, &snakes), 16_000 * MS)
            .unwrap()
            .len(),
        0
    );
    assert_eq!(server.stats().clients_dropped, 1);
    let wrong: [&[[f64; 2]]; 2] = [&a, &a];
    server
        .on_request(&codec::connect_request(None), CLIENT, 16_000 * MS)
        .unwrap();
    let e = server
        .datagrams(&shot(3, 1.0, &wrong), 16_000 * MS)
        .unwrap_err();
    assert!(e.to_string().contains("snake 3 has 8 markers"), "{e}");
    let bad = SceneSnake {
        id: 3000,
        modules: 4,
        module_length_m: 0.1,
    };
    assert!(NatNetServer::new(ServerSetup::unicast(V4_1), vec![bad]).is_err());
}

fn any_version() -> impl Strategy<Value = Version> {
    prop::sample::select(codec::SUPPORTED.to_vec())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// No byte stream panics the decoder, in any version and policy.
    #[test]
    fn any_bytes_decode_without_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..600),
        v in any_version(),
        strict in any::<bool>(),
    ) {
        let p = if strict { ParsePolicy::Strict } else { ParsePolicy::Compatible };
        let _ = codec::decode(&bytes, Some(v), p);
        let _ = codec::decode(&bytes, None, p);
    }

    /// Valid frames cut short or with bytes flipped never panic the client, and cost at most
    /// one frame each.
    #[test]
    fn damaged_frames_never_panic_the_session(
        cut in 0usize..800,
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
        v in any_version(),
    ) {
        let mut cfg = marker_set_cfg();
        cfg.server.bitstream = Some(format!("{}.{}", v.major, v.minor));
        let mut client = Client::new(cfg, TimeBase::Local).unwrap();
        let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
        exchange(&mut client, &mut server, MS);
        exchange(&mut client, &mut server, 2 * MS);
        let a = world_points(8, 1.0);
        let b = world_points(4, 2.0);
        let snakes: [&[[f64; 2]]; 2] = [&a, &b];
        let (_, mut d) = server.datagrams(&shot(1, 0.5, &snakes), 3 * MS).unwrap().remove(0);
        d.truncate(cut.max(1));
        for (i, b) in flips {
            let k = i.index(d.len());
            d[k] ^= b;
        }
        let before = client.stats();
        let _ = client.on_datagram(&d, SERVER, 4 * MS);
        let s = client.stats();
        prop_assert_eq!(s.datagrams, before.datagrams + 1);
        prop_assert!(s.published <= before.published + 2);
        // A rejected datagram leaves the session as it was: a good frame still goes through.
        // (One that decoded, with a flipped frame number, may make the next one look late.)
        if s.frames == before.frames {
            let (_, good) = server.datagrams(&shot(1000, 0.6, &snakes), 5 * MS).unwrap().remove(0);
            let got = client.on_datagram(&good, SERVER, 6 * MS).unwrap();
            prop_assert_eq!(got.frames.len(), 2);
        }
    }

    /// Marker positions, frame numbers and times survive the server's encoder and the client's
    /// decoder in every version (to f32 precision).
    #[test]
    fn codec_round_trips_markers(
        pts in prop::collection::vec((-20.0f64..20.0, -20.0f64..20.0), 8),
        number in any::<i32>(),
        t in 0.0f64..1.0e6,
        v in any_version(),
    ) {
        let a: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let b = world_points(4, 2.0);
        let snakes: [&[[f64; 2]]; 2] = [&a, &b];
        let server = NatNetServer::new(ServerSetup::unicast(v), scene()).unwrap();
        let frame = server.frame(&shot(number, t, &snakes)).unwrap();
        let d = frame.to_datagram(v).unwrap();
        let Inbound::Frame(back) = codec::decode(&d, Some(v), ParsePolicy::Strict).unwrap() else {
            return Err(TestCaseError::fail("not a frame"));
        };
        prop_assert_eq!(back.frame_number, number);
        prop_assert_eq!(back.timing.timestamp, t);
        let map = Mapping::resolve(&marker_set_cfg().snakes, &server.model(v), v).unwrap();
        let got = map.extract(&back, &AxisMap::motive_y_up());
        let p = got[0].1.as_ref().unwrap();
        for (p, q) in p.iter().zip(&a) {
            prop_assert!((p[0] - q[0]).abs() <= 4e-6 && (p[1] - q[1]).abs() <= 4e-6);
        }
    }
}

#[test]
fn shipped_configs_are_valid() {
    let lab =
        MocapConfig::from_toml(include_str!("../../../deploy/config/mocap-lab.toml")).unwrap();
    assert_eq!(lab.server.transport, Transport::Auto);
    assert_eq!(
        (lab.server.command_port, lab.server.data_port),
        (1510, 1511)
    );
    assert_eq!(lab.snakes[0].name.as_deref(), Some("snake0"));
    let sim =
        MocapConfig::from_toml(include_str!("../../../deploy/config/mocap-sim.toml")).unwrap();
    assert_eq!(sim.server.address, Ipv4Addr::LOCALHOST);
    // The sim's scene satisfies the sim config.
    let server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    assert!(Mapping::resolve(&sim.snakes, &server.model(V4_1), V4_1).is_ok());
    assert_eq!(
        sim,
        MocapConfig {
            server: sim.server.clone(),
            ..MocapConfig::loopback(0)
        }
    );
}
