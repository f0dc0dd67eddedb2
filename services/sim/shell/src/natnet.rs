//! `srs-sim --natnet IP`: the simulated motion capture as an OptiTrack NatNet server, so the
//! mocap role (`srs-mocap`) receives it over a real UDP socket exactly as from Motive. The
//! protocol side (requests, the scene's model, frame encoding) is `srs_mocap::server`; this is
//! its socket shell. In this mode the sim publishes no MocapFrame of its own.
//!
//! The command socket (IP:command port) answers NAT_CONNECT, NAT_REQUEST_MODELDEF and the
//! `Bitstream` command and, in unicast, streams each frame to every client that connected and
//! keeps alive, in the bitstream it asked for and was announced; with `--natnet-multicast
//! GROUP` frames go to GROUP:data port from IP:data port, as Motive sends them.
//! Timing as Motive's: `timestamp` is seconds since the sim started, the high-resolution clock
//! (10 MHz) is the sim's stamp clock (CLOCK_MONOTONIC in real time, the sim clock when faster).

use anyhow::{Context, Result, anyhow};
use socket2::{Domain, Protocol, Socket, Type};
use srs_mocap::codec::parse_version;
use srs_mocap::{Dest, NatNetServer, SceneSnake, ServerSetup, Shot};
use srs_runtime::{Ctx, now_ns};
use std::io::ErrorKind;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};

#[derive(clap::Args, Debug, Clone)]
pub struct NatNetArgs {
    /// Serve motion capture as a NatNet server on this address (e.g. 127.0.0.1) instead of
    /// publishing MocapFrame (the mocap role brings it in).
    #[arg(long, value_name = "IP")]
    pub natnet: Option<Ipv4Addr>,
    /// Command port of the NatNet server.
    #[arg(long, env = "SRS_NATNET_COMMAND_PORT", default_value_t = 1510)]
    pub natnet_command_port: u16,
    /// Data port announced in SERVERINFO (multicast frames go there).
    #[arg(long, env = "SRS_NATNET_DATA_PORT", default_value_t = 1511)]
    pub natnet_data_port: u16,
    /// Stream frames to this multicast group instead of unicast to each client.
    #[arg(long, value_name = "GROUP")]
    pub natnet_multicast: Option<Ipv4Addr>,
    /// Bitstream version of the multicast stream, and of a unicast client that asks for none
    /// (NatNet 3+ clients may ask for another, in NAT_CONNECT or `Bitstream,X.Y`): 3.0, 3.1,
    /// 4.0, 4.1.
    #[arg(long, default_value = "4.1")]
    pub natnet_version: String,
}

pub struct NatNetLink {
    server: NatNetServer,
    command: UdpSocket,
    multicast: Option<UdpSocket>,
    /// Markers of the frame being assembled, per snake: one NatNet frame carries every snake.
    staged: Vec<Option<Vec<[f64; 2]>>>,
    staged_frame: u64,
    staged_at: (f64, u64),
    realtime: bool,
    buf: Vec<u8>,
}

impl NatNetLink {
    pub fn open(
        args: &NatNetArgs,
        ip: Ipv4Addr,
        scene: Vec<SceneSnake>,
        realtime: bool,
    ) -> Result<Self> {
        let version =
            parse_version(&args.natnet_version).map_err(|e| anyhow!("--natnet-version {e}"))?;
        if let Some(g) = args.natnet_multicast
            && !g.is_multicast()
        {
            anyhow::bail!("--natnet-multicast {g}: not a multicast address");
        }
        let mut setup = ServerSetup::unicast(version);
        setup.multicast = args.natnet_multicast;
        setup.data_port = args.natnet_data_port;
        let n = scene.len();
        let server = NatNetServer::new(setup, scene)?;
        let bind = SocketAddrV4::new(ip, args.natnet_command_port);
        let command = UdpSocket::bind(bind).with_context(|| {
            format!(
                "binding the NatNet command port {bind} (another server there? choose one with \
                 --natnet-command-port or SRS_NATNET_COMMAND_PORT)"
            )
        })?;
        command
            .set_nonblocking(true)
            .context("making the NatNet command socket non-blocking")?;
        let multicast = match args.natnet_multicast {
            Some(group) => {
                let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
                    .context("creating the NatNet multicast socket")?;
                s.set_multicast_if_v4(&ip)
                    .and_then(|()| s.set_multicast_loop_v4(true))
                    .and_then(|()| s.set_multicast_ttl_v4(1))
                    .with_context(|| format!("multicast to {group} from {ip}"))?;
                // From the data port, as Motive: clients on this host bind that port too (with
                // SO_REUSEADDR, as the NatNet SDK does) to receive.
                let from = SocketAddrV4::new(ip, args.natnet_data_port);
                s.set_reuse_address(true)
                    .and_then(|()| s.bind(&SocketAddr::V4(from).into()))
                    .with_context(|| {
                        format!(
                            "binding the NatNet multicast socket to {from} (choose another \
                             --natnet-data-port or SRS_NATNET_DATA_PORT)"
                        )
                    })?;
                Some(UdpSocket::from(s))
            }
            None => None,
        };
        tracing::info!(command = %bind, %version, multicast = ?args.natnet_multicast,
            data_port = args.natnet_data_port, "NatNet server");
        Ok(Self {
            server,
            command,
            multicast,
            staged: vec![None; n],
            staged_frame: 0,
            staged_at: (0.0, 0),
            realtime,
            buf: vec![0u8; 65_536],
        })
    }

    /// Answers the requests that arrived (NAT_CONNECT, NAT_REQUEST_MODELDEF, keep-alives).
    pub fn serve(&mut self, ctx: &mut Ctx<'_>) {
        let clients = self.server.clients();
        self.receive(ctx);
        if self.server.clients() != clients {
            tracing::info!(clients = self.server.clients(), "NatNet unicast clients");
        }
    }

    fn receive(&mut self, ctx: &mut Ctx<'_>) {
        loop {
            let (n, from) = match self.command.recv_from(&mut self.buf) {
                Ok(r) => r,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) if srs_mocap::transient_recv_error(&e) => {
                    continue;
                }
                Err(e) => {
                    ctx.report_error(&anyhow!("NatNet command socket: {e}"));
                    return;
                }
            };
            match self.server.on_request(&self.buf[..n], from, now_ns()) {
                Ok(Some(reply)) => {
                    if let Err(e) = self.command.send_to(&reply, from) {
                        ctx.report_error(&anyhow!("NatNet reply to {from}: {e}"));
                    }
                }
                Ok(None) => {}
                Err(e) => ctx.report_error(&e.into()),
            }
        }
    }

    /// Snake `k`'s markers (head to tail) of mocap frame `frame` at sim time `t`, stamped
    /// `stamp_ns`; the frame goes out once every snake has given its markers.
    pub fn stage(
        &mut self,
        k: usize,
        frame: u64,
        markers: &[[f64; 2]],
        t: f64,
        stamp_ns: u64,
        ctx: &mut Ctx<'_>,
    ) {
        if frame != self.staged_frame {
            self.staged.iter_mut().for_each(|s| *s = None);
            self.staged_frame = frame;
            self.staged_at = (t, stamp_ns);
        }
        if let Some(s) = self.staged.get_mut(k) {
            *s = Some(markers.to_vec());
        }
        if self.staged.iter().any(Option::is_none) {
            return;
        }
        let pts: Vec<&[[f64; 2]]> = self.staged.iter().flatten().map(Vec::as_slice).collect();
        let (t0, capture_ns) = self.staged_at;
        let now = now_ns();
        let shot = Shot {
            // NatNet numbers frames with an i32 that wraps.
            number: frame as u32 as i32,
            timestamp_s: t0,
            capture_ns,
            transmit_ns: if self.realtime { now } else { capture_ns },
            snakes: &pts,
        };
        let datagrams = match self.server.datagrams(&shot, now) {
            Ok(d) => d,
            Err(e) => {
                ctx.report_error(&e.into());
                return;
            }
        };
        for (dest, bytes) in datagrams {
            let sent = match dest {
                Dest::Peer(a) => self.command.send_to(&bytes, a),
                Dest::Multicast(g) => match &self.multicast {
                    Some(s) => s.send_to(&bytes, g),
                    None => continue,
                },
            };
            if let Err(e) = sent {
                ctx.report_error(&anyhow!("NatNet frame {frame} to {dest:?}: {e}"));
            }
        }
        self.staged.iter_mut().for_each(|s| *s = None);
    }
}
