//! `srs-mocap`: the mocap role. A NatNet client of Motive (or of `srs-sim --natnet`) that
//! publishes each configured snake's markers as MocapFrame at the stream's rate.
//!
//! Unicast frames arrive on the command socket (the one that sent NAT_CONNECT and sends the
//! keep-alives); multicast frames on a data socket joined to the group. Both are drained every
//! millisecond. A bad datagram costs only itself: it is counted, and the counts reach the
//! heartbeat (`srs ps`) once a second; a silent stream turns the role degraded.

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use socket2::{Domain, Protocol, Socket, Type};
use srs_mocap::{Action, Client, ClientError, Health, MocapConfig, Note, Stats, TimeBase};
use srs_msgs::{MocapFrame, RoleState};
use srs_runtime::{ClockMode, CommonArgs, Flow, Pub, Shell, init_tracing, now_ns};
use std::io::ErrorKind;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    version,
    about = "SRS mocap: OptiTrack NatNet client publishing the snakes' markers"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// NatNet server (Motive host) address; overrides server.address of the config.
    #[arg(long, env = "SRS_NATNET_SERVER")]
    server: Option<Ipv4Addr>,
    /// The server's command port; overrides server.command_port.
    #[arg(long, env = "SRS_NATNET_COMMAND_PORT")]
    command_port: Option<u16>,
    /// Multicast data port; overrides server.data_port.
    #[arg(long, env = "SRS_NATNET_DATA_PORT")]
    data_port: Option<u16>,
    /// Local port of the command socket, where unicast frames arrive; overrides
    /// server.local_port.
    #[arg(long, env = "SRS_NATNET_LOCAL_PORT")]
    local_port: Option<u16>,
}

/// Room for bursts: at 480 frames/s of ~700 bytes a stall of a second still fits.
const RECV_BUFFER: usize = 1 << 20;
/// Datagrams taken per socket and pass, so a flood cannot starve the heartbeat.
const MAX_PER_PASS: usize = 4096;

fn load_config(args: &Args) -> Result<MocapConfig> {
    let mut cfg = match &args.common.config {
        Some(p) => {
            let text = srs_msgs::files::read_input(p, "mocap config")?;
            MocapConfig::from_toml(&text)
                .with_context(|| format!("in mocap config {}", p.display()))?
        }
        None => MocapConfig::loopback(args.common.snake),
    };
    let s = &mut cfg.server;
    if let Some(a) = args.server {
        s.address = a;
    }
    if let Some(p) = args.command_port {
        s.command_port = p;
    }
    if let Some(p) = args.data_port {
        s.data_port = p;
    }
    if let Some(p) = args.local_port {
        s.local_port = p;
    }
    cfg.validate()
        .context("mocap config after the command-line overrides")?;
    Ok(cfg)
}

fn udp(bind: SocketAddrV4, reuse: bool) -> Result<UdpSocket> {
    let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
        .context("creating a UDP socket")?;
    if reuse {
        // Several clients on one host may listen to the same multicast port.
        s.set_reuse_address(true).context("setting SO_REUSEADDR")?;
    }
    if let Err(e) = s.set_recv_buffer_size(RECV_BUFFER) {
        tracing::warn!(error = %e, "could not enlarge the receive buffer");
    }
    s.bind(&SocketAddr::V4(bind).into())
        .with_context(|| format!("binding UDP {bind}"))?;
    s.set_nonblocking(true)
        .context("making the socket non-blocking")?;
    Ok(s.into())
}

fn multicast_socket(group: Ipv4Addr, port: u16, interface: Ipv4Addr) -> Result<UdpSocket> {
    let s = udp(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port), true)?;
    s.join_multicast_v4(&group, &interface)
        .with_context(|| format!("joining multicast group {group} on interface {interface}"))?;
    Ok(s)
}

fn log_note(n: &Note) {
    match n {
        Note::Connected {
            application,
            server_version,
            stream_version,
            multicast,
            clock_hz,
        } => tracing::info!(%application, %server_version, %stream_version, clock_hz,
            transport = %multicast.map_or("unicast".to_owned(), |(g, p)| format!("multicast {g}:{p}")),
            "connected to the NatNet server"),
        Note::Downgrading { from, to } => tracing::warn!(%from, %to,
            "the server's bitstream is not supported; asking for another"),
        Note::Described { datasets } => tracing::info!(datasets, "model definitions received"),
        Note::ServerMessage(m) => tracing::info!(message = %m, "server message"),
        Note::StreamRestarted { from, to } => {
            tracing::warn!(
                from,
                to,
                "frame numbers restarted (server restarted or looped)"
            )
        }
        Note::ClockReset { offset_ns } => {
            tracing::info!(
                offset_ms = *offset_ns as f64 * 1e-6,
                "clock offset estimated"
            )
        }
        Note::Unrecognized => tracing::debug!("the server did not recognise a request"),
    }
}

fn log_summary(s: &Stats, secs: f64, offset_ns: Option<i128>) {
    let per_s = |n: u64| if secs > 0.0 { n as f64 / secs } else { 0.0 };
    tracing::info!(
        datagrams = s.datagrams,
        datagrams_per_s = per_s(s.datagrams),
        frames = s.frames,
        frames_per_s = per_s(s.frames),
        published = s.published,
        dropped = s.dropped,
        out_of_order = s.out_of_order,
        duplicates = s.duplicates,
        restarts = s.restarts,
        malformed = s.malformed,
        foreign = s.foreign,
        early = s.early,
        gaps = s.gaps,
        reconnects = s.reconnects,
        clock_offset_ms = offset_ns.map(|o| o as f64 * 1e-6),
        "natnet counters"
    );
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    let cfg = load_config(&args)?;
    let time_base = match args.common.clock {
        ClockMode::Monotonic => TimeBase::Local,
        ClockMode::Source => TimeBase::Server,
    };
    let sc = cfg.server.clone();
    let server = SocketAddr::V4(SocketAddrV4::new(sc.address, sc.command_port));
    let snakes: Vec<u16> = cfg.snakes.iter().map(|s| s.id).collect();
    let mut client = Client::new(cfg, time_base)?;
    let command = udp(SocketAddrV4::new(sc.local_address, sc.local_port), false)
        .context("opening the NatNet command socket")?;
    tracing::info!(%server, local = %command.local_addr()?, ?snakes, "NatNet client");
    let mut shell = Shell::new("mocap", "natnet", &args.common)?;
    shell.set_tick(Duration::from_millis(1));
    let mut pubs: Vec<(u16, Pub<MocapFrame>)> = snakes
        .iter()
        .map(|&id| Ok((id, shell.publisher_for::<MocapFrame>(id)?)))
        .collect::<Result<_>>()?;
    let common = args.common.clone();
    let mut data: Option<UdpSocket> = None;
    let mut buf = vec![0u8; 65_536];
    let started = Instant::now();
    let mut next_report = Instant::now() + Duration::from_secs(1);
    let mut reported = client.stats();
    let mut last_error: Option<String> = None;
    let mut degraded = false;
    shell.run(|ctx| {
        for sock in std::iter::once(&command).chain(data.as_ref()) {
            for _ in 0..MAX_PER_PASS {
                let (n, from) = match sock.recv_from(&mut buf) {
                    Ok(r) => r,
                    Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                    Err(e) if srs_mocap::transient_recv_error(&e) => {
                        continue;
                    }
                    Err(e) => {
                        ctx.report_error(&anyhow!("receiving NatNet datagrams: {e}"));
                        break;
                    }
                };
                match client.on_datagram(&buf[..n], from, now_ns()) {
                    Ok(got) => {
                        got.notes.iter().for_each(log_note);
                        for m in got.frames {
                            if let Some((_, p)) =
                                pubs.iter_mut().find(|(id, _)| *id == m.header.snake)
                            {
                                p.send_at(m, common.stamp_for(m.capture_ns))?;
                            }
                        }
                    }
                    // The model does not fit the config: worth a report on each retry.
                    Err(e @ ClientError::Model(_)) | Err(e @ ClientError::Unsupported { .. }) => {
                        ctx.report_error(&anyhow!(e))
                    }
                    Err(e) => {
                        tracing::debug!(error = %e, bytes = n, %from, "datagram dropped");
                        last_error = Some(e.to_string());
                    }
                }
            }
        }
        let now = now_ns();
        for a in client.poll(now) {
            match a {
                Action::Send(d) => {
                    if let Err(e) = command.send_to(&d, server) {
                        ctx.report_error(&anyhow!("sending to the NatNet server {server}: {e}"));
                    }
                }
                Action::JoinMulticast {
                    group,
                    port,
                    interface,
                } => match multicast_socket(group, port, interface) {
                    Ok(s) => {
                        tracing::info!(%group, port, %interface, "receiving multicast frames");
                        data = Some(s);
                    }
                    Err(e) => ctx.report_error(&e),
                },
            }
        }
        match client.health(now) {
            Health::Streaming => {
                if degraded {
                    tracing::info!("NatNet stream back");
                    degraded = false;
                }
                ctx.set_state(RoleState::Ready);
            }
            h => {
                // Give the handshake the first silence period before calling it a fault.
                let grace = started.elapsed().as_secs_f64() < client.config().stream.silence_s;
                if !degraded && !grace {
                    degraded = true;
                    ctx.set_state(RoleState::Degraded);
                    ctx.report_error(&anyhow!(match h {
                        Health::Silent(s) => format!("no NatNet frame from {server} for {s:.1} s"),
                        Health::Connecting => format!("no answer to NAT_CONNECT from {server}"),
                        Health::Waiting => format!("no NatNet frame from {server} yet"),
                        _ => format!("no usable model definitions from {server}"),
                    }));
                }
            }
        }
        // What bad input and loss cost so far, once a second when it grew.
        if ctx.now >= next_report {
            next_report = ctx.now + Duration::from_secs(1);
            let s = client.stats();
            let bad = |s: &Stats| {
                (
                    s.malformed,
                    s.foreign,
                    s.dropped,
                    s.out_of_order,
                    s.duplicates,
                )
            };
            if bad(&s) != bad(&reported) {
                log_summary(
                    &s,
                    started.elapsed().as_secs_f64(),
                    client.clock_offset_ns(),
                );
                ctx.report_error(&anyhow!(
                    "{} malformed, {} foreign, {} dropped, {} out of order of {} frames; last: {}",
                    s.malformed,
                    s.foreign,
                    s.dropped,
                    s.out_of_order + s.duplicates,
                    s.frames,
                    last_error.as_deref().unwrap_or("-")
                ));
            }
            reported = s;
        }
        Ok(Flow::Continue)
    })?;
    log_summary(
        &client.stats(),
        started.elapsed().as_secs_f64(),
        client.clock_offset_ns(),
    );
    // A unicast server can stop streaming to us at once.
    let _ = command.send_to(&srs_mocap::codec::disconnect(), server);
    Ok(())
}
