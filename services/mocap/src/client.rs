//! The NatNet client session, without sockets: datagrams and the time in, datagrams to send,
//! sockets to open and mocap frames out.
//!
//! The exchange (NatNet SDK 4.1 sample client, paper §2's OptiTrack setup): NAT_CONNECT to the
//! server's command port until NAT_SERVERINFO answers (protocol version, clock frequency,
//! multicast or unicast); NAT_REQUEST_MODELDEF until NAT_MODELDEF answers (names → ids); then
//! NAT_FRAMEOFDATA, on the multicast group's data port or, in unicast, on the command socket,
//! which sends NAT_KEEPALIVE so the server keeps streaming to it. A stream silent for
//! `silence_s` is reported and the handshake starts again (a restarted Motive).
//!
//! Frames are numbered by the server: a gap counts as dropped frames, an older or repeated
//! number is counted and discarded (sensing needs time to run forward); a big step back is a
//! restarted stream. Bad datagrams are counted and cost only themselves.

use crate::clock::{ClockSync, Observed, ticks_to_ns};
use crate::codec::{self, DecodeError, FrameOfData, Inbound, ParsePolicy, ServerInfo, Version};
use crate::config::{AxisMap, ConfigError, MocapConfig, Transport};
use crate::mapping::{Gap, MapError, Mapping};
use srs_msgs::MocapFrame;
use std::net::{Ipv4Addr, SocketAddr};

/// A step back of more than this many frames is a restarted stream, not a late datagram.
const RESTART_FRAMES: i32 = 1000;
/// FrameOfData params bit 1: the tracked models changed (NatNet SDK 4.1 `sFrameOfMocapData`).
const MODELS_CHANGED: u16 = 0x02;

/// What header stamps and `capture_ns` are measured on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeBase {
    /// Our CLOCK_MONOTONIC: the server clock is mapped onto it by the offset estimate.
    Local,
    /// The server's own clock, taken as ours: the simulator's NatNet server runs on the sim
    /// clock of a faster-than-real-time pipeline (`--clock source`).
    Server,
}

/// Something for the shell to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Action {
    /// Send this datagram to the server's command port from the command socket.
    Send(Vec<u8>),
    /// Receive frames from this multicast group on this port (the data socket).
    JoinMulticast {
        group: Ipv4Addr,
        port: u16,
        interface: Ipv4Addr,
    },
}

/// A datagram that was not used, already counted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClientError {
    #[error("datagram from {from}, not the server {server}: ignored")]
    Foreign { from: SocketAddr, server: Ipv4Addr },
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(
        "the server streams NatNet {version}, which this client cannot decode (supported: {supported}); set server.bitstream"
    )]
    Unsupported { version: Version, supported: String },
    #[error("the server's model does not fit the configuration: {0}")]
    Model(#[from] MapError),
}

/// Events worth a log line.
#[derive(Debug, Clone, PartialEq)]
pub enum Note {
    Connected {
        application: String,
        server_version: Version,
        stream_version: Version,
        multicast: Option<(Ipv4Addr, u16)>,
        clock_hz: u64,
    },
    /// Asked for another bitstream because the server's is not supported.
    Downgrading {
        from: Version,
        to: Version,
    },
    Described {
        datasets: usize,
    },
    ServerMessage(String),
    StreamRestarted {
        from: i32,
        to: i32,
    },
    ClockReset {
        offset_ns: i128,
    },
    /// The server did not understand a request (NAT_UNRECOGNIZED_REQUEST).
    Unrecognized,
}

/// What one datagram gave.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Received {
    pub frames: Vec<MocapFrame>,
    pub notes: Vec<Note>,
}

/// Counters of the session.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Stats {
    pub datagrams: u64,
    /// Frames decoded and taken in order.
    pub frames: u64,
    /// Mocap frames produced (one per snake and frame).
    pub published: u64,
    /// Frame numbers skipped: frames that never arrived.
    pub dropped: u64,
    pub out_of_order: u64,
    pub duplicates: u64,
    pub restarts: u64,
    /// Datagrams that did not decode.
    pub malformed: u64,
    /// Datagrams from another host.
    pub foreign: u64,
    /// Frames before the version and model were known.
    pub early: u64,
    /// (snake, frame) pairs without points: missing from the frame or occluded.
    pub gaps: u64,
    pub model_updates: u64,
    pub reconnects: u64,
}

/// The session's condition, for the heartbeat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Health {
    /// No SERVERINFO yet.
    Connecting,
    /// No usable MODELDEF yet.
    Describing,
    /// Connected and described, no frame yet.
    Waiting,
    Streaming,
    /// No frame for this long, s.
    Silent(f64),
}

pub struct Client {
    cfg: MocapConfig,
    axes: AxisMap,
    policy: ParsePolicy,
    time_base: TimeBase,
    requested: Option<Version>,
    info: Option<ServerInfo>,
    version: Option<Version>,
    multicast: Option<(Ipv4Addr, u16)>,
    joined: Option<(Ipv4Addr, u16)>,
    mapping: Option<Mapping>,
    model_pending: bool,
    outbox: Vec<Action>,
    next_connect_ns: u64,
    next_modeldef_ns: u64,
    next_keepalive_ns: u64,
    connected_ns: u64,
    last_frame: Option<i32>,
    last_frame_ns: Option<u64>,
    silent: bool,
    clock: ClockSync,
    stats: Stats,
    last_gap: Option<Gap>,
}

fn secs_ns(s: f64) -> u64 {
    (s * 1e9) as u64
}

impl Client {
    pub fn new(cfg: MocapConfig, time_base: TimeBase) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let axes = AxisMap::new(&cfg.axes)?;
        let requested = match &cfg.server.bitstream {
            Some(b) => Some(codec::parse_version(b).map_err(|e| ConfigError::Invalid {
                field: "server.bitstream".into(),
                message: e.to_string(),
            })?),
            None => None,
        };
        let s = &cfg.stream;
        let clock = ClockSync::new(s.clock_window_s, s.clock_jump_s, s.clock_jump_frames);
        Ok(Self {
            policy: cfg.server.parse.into(),
            axes,
            time_base,
            requested,
            info: None,
            version: None,
            multicast: None,
            joined: None,
            mapping: None,
            model_pending: false,
            outbox: Vec::new(),
            next_connect_ns: 0,
            next_modeldef_ns: 0,
            next_keepalive_ns: 0,
            connected_ns: 0,
            last_frame: None,
            last_frame_ns: None,
            silent: false,
            clock,
            stats: Stats::default(),
            last_gap: None,
            cfg,
        })
    }

    pub fn config(&self) -> &MocapConfig {
        &self.cfg
    }
    pub fn stats(&self) -> Stats {
        self.stats
    }
    /// The stream's bitstream version, once connected.
    pub fn version(&self) -> Option<Version> {
        self.version
    }
    /// Our clock minus the server's, ns (None before the first frame, or with the server's
    /// clock as time base).
    pub fn clock_offset_ns(&self) -> Option<i128> {
        match self.time_base {
            TimeBase::Local => self.clock.offset(),
            TimeBase::Server => None,
        }
    }
    /// Why the last frame without points for some snake had none.
    pub fn last_gap(&self) -> Option<&Gap> {
        self.last_gap.as_ref()
    }

    fn unicast(&self) -> bool {
        self.info.is_some() && self.multicast.is_none()
    }

    /// Datagrams due at `now_ns`: connect and MODELDEF retries, keep-alives; sockets to open.
    pub fn poll(&mut self, now_ns: u64) -> Vec<Action> {
        let s = &self.cfg.stream;
        let (retry, keepalive) = (secs_ns(s.retry_s), secs_ns(s.keepalive_s));
        let mut out = std::mem::take(&mut self.outbox);
        let silent = matches!(self.health(now_ns), Health::Silent(_));
        if silent && !self.silent {
            self.silent = true;
            self.next_connect_ns = now_ns;
        }
        // Before SERVERINFO, and again while silent: the server may have restarted.
        if (self.info.is_none() || self.silent) && now_ns >= self.next_connect_ns {
            out.push(Action::Send(codec::connect_request(self.requested)));
            self.next_connect_ns = now_ns + retry;
        }
        if self.info.is_some() && self.model_pending && now_ns >= self.next_modeldef_ns {
            out.push(Action::Send(codec::modeldef_request()));
            self.next_modeldef_ns = now_ns + retry;
        }
        if self.unicast() && now_ns >= self.next_keepalive_ns {
            out.push(Action::Send(codec::keepalive()));
            self.next_keepalive_ns = now_ns + keepalive;
        }
        out
    }

    pub fn health(&self, now_ns: u64) -> Health {
        if self.info.is_none() {
            return Health::Connecting;
        }
        let since = self.last_frame_ns.unwrap_or(self.connected_ns);
        let quiet = now_ns.saturating_sub(since) as f64 * 1e-9;
        if quiet > self.cfg.stream.silence_s {
            Health::Silent(quiet)
        } else if self.mapping.is_none() {
            Health::Describing
        } else if self.last_frame_ns.is_none() {
            Health::Waiting
        } else {
            Health::Streaming
        }
    }

    /// One datagram from `from`, received at `rx_ns` on our clock.
    pub fn on_datagram(
        &mut self,
        bytes: &[u8],
        from: SocketAddr,
        rx_ns: u64,
    ) -> Result<Received, ClientError> {
        self.stats.datagrams += 1;
        let server = self.cfg.server.address;
        if from.ip() != server {
            self.stats.foreign += 1;
            return Err(ClientError::Foreign { from, server });
        }
        let msg = match codec::decode(bytes, self.version, self.policy) {
            Ok(m) => m,
            Err(e @ DecodeError::NoVersion { .. }) => {
                self.stats.early += 1;
                return Err(e.into());
            }
            Err(e) => {
                self.stats.malformed += 1;
                return Err(e.into());
            }
        };
        let mut got = Received::default();
        match msg {
            Inbound::ServerInfo(info) => self.on_server_info(info, rx_ns, &mut got)?,
            Inbound::ModelDef(model) => {
                if self.model_pending {
                    self.on_model(&model, &mut got)?;
                }
            }
            Inbound::Frame(f) => self.on_frame(&f, rx_ns, &mut got),
            Inbound::Message(m) => got.notes.push(Note::ServerMessage(m)),
            Inbound::Other { id, .. } => {
                if id == natnet::NAT_UNRECOGNIZED_REQUEST {
                    got.notes.push(Note::Unrecognized);
                }
            }
        }
        Ok(got)
    }

    fn on_server_info(
        &mut self,
        info: ServerInfo,
        rx_ns: u64,
        got: &mut Received,
    ) -> Result<(), ClientError> {
        if self.info.is_some() && !self.silent {
            // A late answer to a retry: nothing new.
            return Ok(());
        }
        let sc = &self.cfg.server;
        let multicast = match sc.transport {
            Transport::Unicast => None,
            Transport::Multicast => Some((sc.multicast_group, sc.data_port)),
            Transport::Auto => info
                .connection
                .multicast
                .then(|| (info.multicast_group(), info.connection.data_port)),
        };
        // A requested bitstream applies to a unicast stream of a NatNet 3+ server only.
        let version = match self.requested {
            Some(r) if multicast.is_none() && info.protocol_version.major >= 3 => r,
            _ => info.protocol_version,
        };
        if !codec::supported(version) {
            if multicast.is_none() && self.requested.is_none() && info.protocol_version.major >= 3 {
                let to = codec::SUPPORTED[codec::SUPPORTED.len() - 1];
                self.requested = Some(to);
                self.next_connect_ns = rx_ns;
                got.notes.push(Note::Downgrading { from: version, to });
                return Ok(());
            }
            return Err(ClientError::Unsupported {
                version,
                supported: codec::supported_list(),
            });
        }
        if self.info.is_some() {
            self.stats.reconnects += 1;
        }
        // A new session: the server may be another process with another clock and numbering.
        self.clock.reset();
        self.last_frame = None;
        self.silent = false;
        self.connected_ns = rx_ns;
        self.last_frame_ns = None;
        if self.version != Some(version) {
            self.mapping = None;
        }
        self.version = Some(version);
        self.multicast = multicast;
        if let Some((group, port)) = multicast
            && self.joined != Some((group, port))
        {
            self.outbox.push(Action::JoinMulticast {
                group,
                port,
                interface: sc.local_address,
            });
            self.joined = Some((group, port));
        }
        self.model_pending = true;
        self.next_modeldef_ns = rx_ns;
        self.next_keepalive_ns = rx_ns;
        got.notes.push(Note::Connected {
            application: info.application_name.clone(),
            server_version: info.server_version,
            stream_version: version,
            multicast,
            clock_hz: info.high_res_clock_frequency,
        });
        self.info = Some(info);
        Ok(())
    }

    fn on_model(&mut self, model: &codec::ModelDef, got: &mut Received) -> Result<(), ClientError> {
        let Some(v) = self.version else {
            return Ok(());
        };
        // A model that does not fit leaves the previous mapping in place (and is retried).
        let m = Mapping::resolve(&self.cfg.snakes, model, v)?;
        self.mapping = Some(m);
        self.model_pending = false;
        self.stats.model_updates += 1;
        got.notes.push(Note::Described {
            datasets: model.datasets.len(),
        });
        Ok(())
    }

    fn on_frame(&mut self, f: &FrameOfData, rx_ns: u64, got: &mut Received) {
        let n = f.frame_number;
        if let Some(last) = self.last_frame {
            let d = n.wrapping_sub(last);
            if d == 0 {
                self.stats.duplicates += 1;
                return;
            }
            if (-RESTART_FRAMES..0).contains(&d) {
                self.stats.out_of_order += 1;
                return;
            }
            if d < 0 {
                self.stats.restarts += 1;
                self.clock.reset();
                got.notes.push(Note::StreamRestarted { from: last, to: n });
            } else {
                self.stats.dropped += (d - 1) as u64;
            }
        }
        self.last_frame = Some(n);
        self.last_frame_ns = Some(rx_ns);
        self.silent = false;
        self.stats.frames += 1;
        if f.params & MODELS_CHANGED != 0 {
            self.model_pending = true;
        }
        let Some(mapping) = &self.mapping else {
            self.stats.early += 1;
            return;
        };
        let (capture_ns, transmit_ns) = self.server_times(f);
        let capture = match self.time_base {
            TimeBase::Server => Some(capture_ns),
            TimeBase::Local => {
                if self.clock.observe(transmit_ns, rx_ns) == Observed::Reset
                    && let Some(o) = self.clock.offset()
                {
                    got.notes.push(Note::ClockReset { offset_ns: o });
                }
                self.clock.to_local(capture_ns)
            }
        };
        // A server time before our clock's zero is no time of ours: take the arrival.
        let capture = capture.unwrap_or(rx_ns);
        for (snake, points) in mapping.extract(f, &self.axes) {
            match points {
                Ok(p) => match MocapFrame::new(snake, &p) {
                    Ok(mut m) => {
                        m.frame = u64::from(n as u32);
                        m.capture_ns = capture;
                        m.header.origin_ns = capture;
                        got.frames.push(m);
                        self.stats.published += 1;
                    }
                    Err(_) => self.stats.gaps += 1,
                },
                Err(g) => {
                    if g.model_changed() {
                        self.model_pending = true;
                    }
                    self.stats.gaps += 1;
                    self.last_gap = Some(g);
                }
            }
        }
    }

    /// Capture (mid-exposure) and transmit time of a frame on the server clock, ns: its
    /// high-resolution ticks (NatNet 3+), else its software timestamp.
    fn server_times(&self, f: &FrameOfData) -> (u64, u64) {
        let hz = self.info.as_ref().map_or(0, |i| i.high_res_clock_frequency);
        let t = &f.timing;
        match (
            ticks_to_ns(t.camera_mid_exposure, hz).filter(|&v| v > 0),
            ticks_to_ns(t.transmit, hz).filter(|&v| v > 0),
        ) {
            (Some(c), Some(x)) => (c, x),
            _ => {
                let ns = if t.timestamp.is_finite() && t.timestamp > 0.0 {
                    (t.timestamp * 1e9) as u64
                } else {
                    0
                };
                (ns, ns)
            }
        }
    }
}
