//! The server side of NatNet, without sockets, for the simulator: it answers NAT_CONNECT with
//! NAT_SERVERINFO and NAT_REQUEST_MODELDEF with NAT_MODELDEF, keeps the unicast clients that
//! connected (and keep alive), and encodes each motion-capture frame as NAT_FRAMEOFDATA in the
//! bitstream each client asked for, so the mocap service meets the same bytes as from Motive.
//!
//! Versions, per client: a unicast client streams the bitstream its NAT_CONNECT asks for (when
//! supported; else the server's), and its NAT_SERVERINFO announces exactly that version, since
//! clients decode by the announcement (OptiTrack's Python sample does). The SDK's
//! `Bitstream,X.Y` command (NAT_REQUEST) switches one unicast client's stream and is answered
//! with a 4-byte status, 0 done, 1 refused; `Bitstream` alone answers `Bitstream,X.Y` (the
//! client's current one). The multicast stream is shared: it has the server's version, which
//! every client is announced, and a switch to another version is refused.
//!
//! The scene, per snake `N` with `n` modules, in Motive's default frame (y up, metres):
//! - marker set `snakeN`: 2n markers head to tail, module i's head end `mI_head` then its tail
//!   end `mI_tail` (I = i + 1), a marker height above the floor; and Motive's `all` set;
//! - rigid body `snakeN_mI` per module (streaming id 16·N + I): pivot at the module's middle,
//!   yaw about the vertical, two markers `head`, `tail` also streamed as labeled markers
//!   (id `body << 16 | k`, k = 1 head, 2 tail) with Motive's flags for a seen marker of a model,
//!   [`LABELED_MARKER_PARAMS`].

use crate::clock::ns_to_ticks;
use crate::codec::{
    self, DataSet, FrameOfData, LabeledMarker, MarkerSet, MarkerSetDef, ModelDef, RigidBody,
    RigidBodyDef, RigidBodyMarkers, ServerInfo, Version,
};
use crate::config::AxisMap;
use natnet::{ConnectionInfo, FrameTiming, RawSection};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};

mod commands;
#[cfg(test)]
mod tests;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServerError {
    #[error("request from {from}: {source}")]
    Request {
        from: SocketAddr,
        source: codec::DecodeError,
    },
    #[error("request from {from}: {name} (id {id}) is something a server sends, not a request")]
    NotARequest {
        from: SocketAddr,
        name: &'static str,
        id: u16,
    },
    #[error("the NatNet server streams version {0}, which is not one of {supported}", supported = codec::supported_list())]
    Unsupported(Version),
    #[error("snake {snake}: {why}")]
    Scene { snake: u16, why: String },
    #[error("frame {frame}: snake {snake} has {got} markers, the scene {expected}")]
    Markers {
        frame: i32,
        snake: u16,
        got: usize,
        expected: usize,
    },
    #[error("frame {frame}: {what}: {reason}")]
    Encode {
        frame: i32,
        what: &'static str,
        reason: String,
    },
}

/// One snake of the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSnake {
    pub id: u16,
    pub modules: usize,
    /// Straight length of a module between its two markers, m (for the rigid body model).
    pub module_length_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ServerSetup {
    pub application: String,
    pub application_version: Version,
    /// The server's own bitstream version (clients of NatNet 3+ may ask for another).
    pub version: Version,
    /// High-resolution clock of the frame stamps, ticks per second.
    pub clock_hz: u64,
    /// Stream to this group (on `data_port`); `None`: unicast to each connected client.
    pub multicast: Option<Ipv4Addr>,
    /// The data port announced in SERVERINFO (multicast frames go there).
    pub data_port: u16,
    /// A unicast client silent this long (no keep-alive) is dropped, s.
    pub client_timeout_s: f64,
    /// Height of the markers above the floor, m.
    pub marker_height_m: f64,
}

impl ServerSetup {
    pub fn unicast(version: Version) -> Self {
        Self {
            application: "srs-sim".into(),
            application_version: Version::new(0, 1, 0, 0),
            version,
            clock_hz: 10_000_000,
            multicast: None,
            data_port: 1511,
            client_timeout_s: 10.0,
            marker_height_m: 0.02,
        }
    }
}

/// Where a datagram goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    Peer(SocketAddr),
    Multicast(SocketAddrV4),
}

/// One frame's worth of motion capture.
#[derive(Debug, Clone, Copy)]
pub struct Shot<'a> {
    pub number: i32,
    /// Software timestamp: seconds since the server started.
    pub timestamp_s: f64,
    /// Mid-exposure and transmit on the server's clock, ns.
    pub capture_ns: u64,
    pub transmit_ns: u64,
    /// World markers head to tail, per snake in scene order.
    pub snakes: &'a [&'a [[f64; 2]]],
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Peer {
    addr: SocketAddr,
    version: Version,
    last_seen_ns: u64,
}

#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ServerStats {
    pub requests: u64,
    pub bad_requests: u64,
    pub frames: u64,
    pub datagrams: u64,
    pub clients_dropped: u64,
}

pub struct NatNetServer {
    setup: ServerSetup,
    scene: Vec<SceneSnake>,
    axes: AxisMap,
    peers: Vec<Peer>,
    stats: ServerStats,
}

/// Labeled-marker params (NatNet SDK `sMarker::params`): bit 0 occluded, bit 1 position from
/// the point cloud, bit 2 position solved from the model, bit 3 the marker belongs to a model,
/// bit 4 unlabeled, bit 5 active. Motive streams a seen marker of a rigid body as 0x0A.
pub const LABELED_MARKER_PARAMS: u16 = 0x02 | 0x08;

/// Motive names labeled marker k of rigid body `body` as `body << 16 | k`.
fn marker_id(body: i32, k: i32) -> i32 {
    (body << 16) | k
}

fn body_id(snake: u16, module: usize) -> i32 {
    i32::from(snake) * 16 + module as i32 + 1
}

impl NatNetServer {
    pub fn new(setup: ServerSetup, scene: Vec<SceneSnake>) -> Result<Self, ServerError> {
        if !codec::supported(setup.version) {
            return Err(ServerError::Unsupported(setup.version));
        }
        for s in &scene {
            let bad = |why: String| ServerError::Scene { snake: s.id, why };
            if s.modules == 0 || s.modules > 15 {
                return Err(bad(format!(
                    "{} modules; 1..=15 fit the id scheme",
                    s.modules
                )));
            }
            if 2 * s.modules > srs_msgs::MAX_MARKERS {
                return Err(bad(format!(
                    "{} markers exceed a mocap frame",
                    2 * s.modules
                )));
            }
            // Labeled marker ids carry the body id in 16 signed bits.
            if body_id(s.id, s.modules) > i32::from(i16::MAX) {
                return Err(bad(
                    "snake id too large for NatNet rigid body ids (max 2046)".into(),
                ));
            }
            if !(s.module_length_m.is_finite() && s.module_length_m > 0.0) {
                return Err(bad(format!("module length {} m", s.module_length_m)));
            }
        }
        Ok(Self {
            setup,
            scene,
            axes: AxisMap::motive_y_up(),
            peers: Vec::new(),
            stats: ServerStats::default(),
        })
    }

    pub fn stats(&self) -> ServerStats {
        self.stats
    }
    pub fn clients(&self) -> usize {
        self.peers.len()
    }

    /// SERVERINFO for a client that streams bitstream `version`.
    pub fn server_info(&self, version: Version) -> ServerInfo {
        let (multicast, group) = match self.setup.multicast {
            Some(g) => (true, g.octets()),
            None => (false, [0; 4]),
        };
        ServerInfo {
            application_name: self.setup.application.clone(),
            server_version: self.setup.application_version,
            protocol_version: version,
            high_res_clock_frequency: self.setup.clock_hz,
            connection: ConnectionInfo {
                data_port: self.setup.data_port,
                multicast,
                multicast_group: group,
            },
        }
    }

    /// The scene's data descriptions in bitstream `v`.
    pub fn model(&self, v: Version) -> ModelDef {
        let mut datasets = Vec::new();
        let mut all = Vec::new();
        for s in &self.scene {
            let names: Vec<String> = (1..=s.modules)
                .flat_map(|i| [format!("m{i}_head"), format!("m{i}_tail")])
                .collect();
            all.extend(names.iter().map(|n| format!("snake{}_{n}", s.id)));
            datasets.push(DataSet::MarkerSet(MarkerSetDef {
                name: format!("snake{}", s.id),
                marker_names: names,
            }));
        }
        datasets.push(DataSet::MarkerSet(MarkerSetDef {
            name: "all".into(),
            marker_names: all,
        }));
        for s in &self.scene {
            let half = 0.5 * s.module_length_m;
            let markers = RigidBodyMarkers {
                offsets: vec![
                    self.axes.to_mocap([half, 0.0], 0.0),
                    self.axes.to_mocap([-half, 0.0], 0.0),
                ],
                labels: vec![0, 0],
                names: vec!["head".into(), "tail".into()],
            };
            for i in 0..s.modules {
                datasets.push(DataSet::RigidBody(RigidBodyDef {
                    name: format!("snake{}_m{}", s.id, i + 1),
                    id: body_id(s.id, i),
                    parent_id: -1,
                    offset: [0.0; 3],
                    tail: codec::rigid_body_tail(&markers, v),
                }));
            }
        }
        ModelDef { datasets }
    }

    /// One request from `from` at `now_ns`; the reply goes back to `from`.
    pub fn on_request(
        &mut self,
        bytes: &[u8],
        from: SocketAddr,
        now_ns: u64,
    ) -> Result<Option<Vec<u8>>, ServerError> {
        self.stats.requests += 1;
        let id = codec::message_id(bytes).map_err(|source| {
            self.stats.bad_requests += 1;
            ServerError::Request { from, source }
        })?;
        let peer = self.peers.iter().position(|p| p.addr == from);
        if let Some(i) = peer {
            self.peers[i].last_seen_ns = now_ns;
        }
        let reply =
            match id {
                natnet::NAT_CONNECT => {
                    let version = match codec::requested_version(bytes) {
                        Some(r) if codec::supported(r) && self.setup.multicast.is_none() => r,
                        _ => self.setup.version,
                    };
                    if self.setup.multicast.is_none() {
                        let p = Peer {
                            addr: from,
                            version,
                            last_seen_ns: now_ns,
                        };
                        match peer {
                            Some(i) => self.peers[i] = p,
                            None => self.peers.push(p),
                        }
                    }
                    Some(self.server_info(version).to_datagram().map_err(|e| {
                        ServerError::Encode {
                            frame: -1,
                            what: "SERVERINFO",
                            reason: e.to_string(),
                        }
                    })?)
                }
                natnet::NAT_REQUEST_MODELDEF => {
                    let v = peer.map_or(self.setup.version, |i| self.peers[i].version);
                    Some(
                        self.model(v)
                            .to_datagram(v)
                            .map_err(|e| ServerError::Encode {
                                frame: -1,
                                what: "MODELDEF",
                                reason: e.to_string(),
                            })?,
                    )
                }
                natnet::NAT_KEEPALIVE => None,
                natnet::NAT_DISCONNECT => {
                    self.peers.retain(|p| p.addr != from);
                    None
                }
                natnet::NAT_REQUEST => Some(self.on_command(bytes, peer)),
                natnet::NAT_REQUEST_FRAMEOFDATA => {
                    Some(codec::datagram(natnet::NAT_UNRECOGNIZED_REQUEST, &[]))
                }
                id => {
                    self.stats.bad_requests += 1;
                    return Err(ServerError::NotARequest {
                        from,
                        name: codec::message_name(id),
                        id,
                    });
                }
            };
        Ok(reply)
    }

    /// The frame of data of a shot (encoded per client by [`Self::datagrams`]).
    pub fn frame(&self, shot: &Shot<'_>) -> Result<FrameOfData, ServerError> {
        let h = self.setup.marker_height_m;
        let mut marker_sets = Vec::with_capacity(self.scene.len() + 1);
        let mut all = Vec::new();
        let mut rigid_bodies = Vec::new();
        let mut labeled_markers = Vec::new();
        if shot.snakes.len() != self.scene.len() {
            return Err(ServerError::Encode {
                frame: shot.number,
                what: "scene",
                reason: format!(
                    "{} snakes given, the scene has {}",
                    shot.snakes.len(),
                    self.scene.len()
                ),
            });
        }
        for (s, pts) in self.scene.iter().zip(shot.snakes) {
            if pts.len() != 2 * s.modules {
                return Err(ServerError::Markers {
                    frame: shot.number,
                    snake: s.id,
                    got: pts.len(),
                    expected: 2 * s.modules,
                });
            }
            let markers: Vec<[f32; 3]> = pts.iter().map(|&p| self.axes.to_mocap(p, h)).collect();
            all.extend_from_slice(&markers);
            marker_sets.push(MarkerSet {
                name: format!("snake{}", s.id),
                markers: markers.clone(),
            });
            let (up, sign) = self.axes.up_axis();
            for i in 0..s.modules {
                let (head, tail) = (pts[2 * i], pts[2 * i + 1]);
                let mid = [(head[0] + tail[0]) / 2.0, (head[1] + tail[1]) / 2.0];
                let yaw = (head[1] - tail[1]).atan2(head[0] - tail[0]);
                let mut q = [0.0f32, 0.0, 0.0, (0.5 * yaw).cos() as f32];
                q[up] = (sign * (0.5 * yaw).sin()) as f32;
                let id = body_id(s.id, i);
                rigid_bodies.push(RigidBody {
                    id,
                    position: self.axes.to_mocap(mid, h),
                    orientation: q,
                    mean_marker_error: 0.0002,
                    params: 0x01,
                });
                for (k, m) in [markers[2 * i], markers[2 * i + 1]].into_iter().enumerate() {
                    labeled_markers.push(LabeledMarker {
                        id: marker_id(id, k as i32 + 1),
                        position: m,
                        size: 0.014,
                        params: LABELED_MARKER_PARAMS,
                        residual: 0.0002,
                    });
                }
            }
        }
        marker_sets.push(MarkerSet {
            name: "all".into(),
            markers: all,
        });
        let hz = self.setup.clock_hz;
        let empty = || RawSection {
            count: 0,
            payload: Vec::new(),
        };
        Ok(FrameOfData {
            frame_number: shot.number,
            marker_sets,
            other_markers: Vec::new(),
            rigid_bodies,
            skeletons: empty(),
            assets: empty(),
            labeled_markers,
            force_plates: empty(),
            devices: empty(),
            timing: FrameTiming {
                timecode: 0,
                timecode_subframe: 0,
                timestamp: shot.timestamp_s,
                camera_mid_exposure: ns_to_ticks(shot.capture_ns, hz),
                camera_data_received: ns_to_ticks(shot.capture_ns, hz),
                transmit: ns_to_ticks(shot.transmit_ns, hz),
                precision_timestamp_secs: 0,
                precision_timestamp_fractional_secs: 0,
            },
            params: 0,
        })
    }

    /// The datagrams of one frame: to the multicast group, or to each live unicast client in
    /// its bitstream. Clients silent past the timeout are dropped first.
    pub fn datagrams(
        &mut self,
        shot: &Shot<'_>,
        now_ns: u64,
    ) -> Result<Vec<(Dest, Vec<u8>)>, ServerError> {
        let timeout = (self.setup.client_timeout_s * 1e9) as u64;
        let before = self.peers.len();
        self.peers
            .retain(|p| now_ns.saturating_sub(p.last_seen_ns) <= timeout);
        self.stats.clients_dropped += (before - self.peers.len()) as u64;
        let mut out = Vec::new();
        if self.setup.multicast.is_none() && self.peers.is_empty() {
            return Ok(out);
        }
        let frame = self.frame(shot)?;
        let encode = |v: Version| {
            frame.to_datagram(v).map_err(|e| ServerError::Encode {
                frame: shot.number,
                what: "FrameOfData",
                reason: e.to_string(),
            })
        };
        match self.setup.multicast {
            Some(group) => out.push((
                Dest::Multicast(SocketAddrV4::new(group, self.setup.data_port)),
                encode(self.setup.version)?,
            )),
            None => {
                let mut by_version: Vec<(Version, Vec<u8>)> = Vec::new();
                for p in &self.peers {
                    let bytes = match by_version.iter().find(|(v, _)| *v == p.version) {
                        Some((_, b)) => b.clone(),
                        None => {
                            let b = encode(p.version)?;
                            by_version.push((p.version, b.clone()));
                            b
                        }
                    };
                    out.push((Dest::Peer(p.addr), bytes));
                }
            }
        }
        self.stats.frames += 1;
        self.stats.datagrams += out.len() as u64;
        Ok(out)
    }
}
