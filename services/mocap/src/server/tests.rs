//! The server's per-client versions, the `Bitstream` command and the labeled-marker flags.

use crate::codec::{self, Inbound, ParsePolicy, Version};
use crate::server::{Dest, LABELED_MARKER_PARAMS, NatNetServer, ServerSetup};
use crate::tests::{V3_0, V3_1, V4_0, V4_1, scene, shot, world_points};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};

/// The reply to a request from `from`, decoded: (message id, payload).
fn ask(server: &mut NatNetServer, request: &[u8], from: SocketAddr) -> (u16, Vec<u8>) {
    let reply = server
        .on_request(request, from, 0)
        .unwrap()
        .expect("a reply");
    (
        codec::message_id(&reply).unwrap(),
        reply[codec::HEADER_LEN..].to_vec(),
    )
}

fn announced(server: &mut NatNetServer, request: &[u8], from: SocketAddr) -> Version {
    let (id, _) = ask(server, request, from);
    assert_eq!(id, 1, "SERVERINFO");
    let info = server.on_request(request, from, 0).unwrap().unwrap();
    let Inbound::ServerInfo(i) = codec::decode(&info, None, ParsePolicy::Strict).unwrap() else {
        panic!("not SERVERINFO");
    };
    i.protocol_version
}

/// The versions whose encoding of one shot's frame each destination was sent (3.0, 3.1 and
/// 4.0 frames of this scene may be the same bytes; 4.1's are not).
fn streamed(server: &mut NatNetServer) -> Vec<(Dest, Vec<Version>)> {
    let a = world_points(8, 1.0);
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    let frame = server.frame(&shot(1, 1.0, &snakes)).unwrap();
    let mut out: Vec<(Dest, Vec<Version>)> = server
        .datagrams(&shot(1, 1.0, &snakes), 0)
        .unwrap()
        .into_iter()
        .map(|(dest, d)| {
            let fits = codec::SUPPORTED
                .into_iter()
                .filter(|&v| frame.to_datagram(v).unwrap() == d)
                .collect();
            (dest, fits)
        })
        .collect();
    out.sort_by_key(|(d, _)| format!("{d:?}"));
    out
}

fn one(v: Version) -> Vec<Version> {
    let a = world_points(8, 1.0);
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    let server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    let frame = server.frame(&shot(1, 1.0, &snakes)).unwrap();
    let d = frame.to_datagram(v).unwrap();
    codec::SUPPORTED
        .into_iter()
        .filter(|&w| frame.to_datagram(w).unwrap() == d)
        .collect()
}

#[test]
fn each_unicast_client_is_announced_the_version_it_is_streamed() {
    let mut server = NatNetServer::new(ServerSetup::unicast(V3_1), scene()).unwrap();
    let sdk = SocketAddr::from(([127, 0, 0, 1], 50_001));
    let plain = SocketAddr::from(([127, 0, 0, 1], 50_002));
    let odd = SocketAddr::from(([127, 0, 0, 1], 50_003));
    // OptiTrack's sample asks for 4.1, ours for nothing, another for an unsupported 4.2.
    assert_eq!(
        announced(&mut server, &codec::connect_request(Some(V4_1)), sdk),
        V4_1
    );
    assert_eq!(
        announced(&mut server, &codec::connect_request(None), plain),
        V3_1
    );
    assert_eq!(
        announced(
            &mut server,
            &codec::connect_request(Some(Version::new(4, 2, 0, 0))),
            odd
        ),
        V3_1
    );
    assert_eq!(one(V4_1), [V4_1], "4.1 frames are told apart");
    assert_eq!(
        streamed(&mut server),
        [
            (Dest::Peer(sdk), one(V4_1)),
            (Dest::Peer(plain), one(V3_1)),
            (Dest::Peer(odd), one(V3_1))
        ]
    );
}

#[test]
fn bitstream_switches_one_unicast_client_as_the_sdk_asks() {
    let mut server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    let sdk = SocketAddr::from(([127, 0, 0, 1], 50_001));
    let other = SocketAddr::from(([127, 0, 0, 1], 50_002));
    let stranger = SocketAddr::from(([127, 0, 0, 1], 50_003));
    for c in [sdk, other] {
        announced(&mut server, &codec::connect_request(Some(V4_1)), c);
    }
    let ok = (3, 0i32.to_le_bytes().to_vec());
    let refused = (3, 1i32.to_le_bytes().to_vec());
    // The sample's "Bitstream,%1.1d.%1.1d": a 4-byte status 0, and the stream follows.
    assert_eq!(
        ask(&mut server, &codec::command_request("Bitstream,3.0"), sdk),
        ok
    );
    assert_eq!(
        ask(&mut server, &codec::command_request("Bitstream"), sdk),
        (3, b"Bitstream,3.0\0".to_vec())
    );
    assert_eq!(
        streamed(&mut server),
        [(Dest::Peer(sdk), one(V3_0)), (Dest::Peer(other), one(V4_1))]
    );
    let md = server
        .on_request(&codec::modeldef_request(), sdk, 0)
        .unwrap()
        .unwrap();
    assert!(codec::decode(&md, Some(V3_0), ParsePolicy::Strict).is_ok());
    // Unsupported, malformed, or from a client that never connected: refused, nothing changes.
    for bad in ["Bitstream,4.2", "Bitstream,x", "Bitstream,"] {
        assert_eq!(
            ask(&mut server, &codec::command_request(bad), sdk),
            refused,
            "{bad}"
        );
    }
    assert_eq!(
        ask(
            &mut server,
            &codec::command_request("Bitstream,3.1"),
            stranger
        ),
        refused
    );
    assert_eq!(server.clients(), 2);
    assert!(streamed(&mut server).contains(&(Dest::Peer(sdk), one(V3_0))));
    // The sample's follow-up playback commands are not something a live sim does.
    assert_eq!(
        ask(&mut server, &codec::command_request("TimelinePlay"), sdk).0,
        100
    );
    // A new NAT_CONNECT is a new session: the version it asks for.
    assert_eq!(
        announced(&mut server, &codec::connect_request(Some(V4_0)), sdk),
        V4_0
    );
}

#[test]
fn multicast_announces_and_keeps_the_shared_version() {
    let mut setup = ServerSetup::unicast(V3_1);
    setup.multicast = Some(Ipv4Addr::new(239, 255, 42, 99));
    let mut server = NatNetServer::new(setup, scene()).unwrap();
    let sdk = SocketAddr::from(([127, 0, 0, 1], 50_001));
    assert_eq!(
        announced(&mut server, &codec::connect_request(Some(V4_1)), sdk),
        V3_1
    );
    assert_eq!(
        ask(&mut server, &codec::command_request("Bitstream,4.1"), sdk),
        (3, 1i32.to_le_bytes().to_vec())
    );
    assert_eq!(
        ask(&mut server, &codec::command_request("Bitstream,3.1"), sdk),
        (3, 0i32.to_le_bytes().to_vec())
    );
    let group = SocketAddrV4::new(Ipv4Addr::new(239, 255, 42, 99), 1511);
    assert_eq!(streamed(&mut server), [(Dest::Multicast(group), one(V3_1))]);
    assert_ne!(one(V3_1), one(V4_1));
}

#[test]
fn labeled_markers_carry_motives_flags() {
    let server = NatNetServer::new(ServerSetup::unicast(V4_1), scene()).unwrap();
    let a = world_points(8, 1.0);
    let b = world_points(4, 2.0);
    let snakes: [&[[f64; 2]]; 2] = [&a, &b];
    let f = server.frame(&shot(1, 1.0, &snakes)).unwrap();
    assert_eq!(f.labeled_markers.len(), 12);
    assert_eq!(LABELED_MARKER_PARAMS, 0x0A);
    for m in &f.labeled_markers {
        assert_eq!(m.params, 0x0A, "{m:?}");
        // Seen (not occluded), so the mapping keeps it.
        assert_eq!(m.params & 0x01, 0);
    }
}
