//! The live view: every srs topic of a prefix, and the scene, to Foxglove over WebSocket.
//!
//! Services are discovered every 250 ms (on a thread of its own) and tapped (plain subscribers: safe overflow, the
//! publishers never wait), polled every millisecond at most. Each sample goes out raw on a channel
//! named after its service, with the recorder's schema (ros2msg, `cdr`: the 4-byte header and the
//! payload's exact bytes), and through the scene library to `srs/<snake>/scene`, `srs/health` and
//! `srs/log`. The Foxglove server is read-only (no client publishing, services or parameters) and
//! sits behind the subprotocol bridge (`bridge.rs`), so both `foxglove.sdk.v1` and the legacy
//! `foxglove.websocket.v1` viewers connect. Loopback by default: whoever reaches the port sees
//! every topic.

mod bridge;

use anyhow::{Context, Result};
use clap::Parser;
use foxglove::{ChannelBuilder, PartialMetadata, RawChannel, WebSocketServer};
use srs_msgs::TopicName;
use srs_runtime::{
    CommonArgs, Flow, Shell, Tap, WaitMode, init_tracing, iox_config, open_node, open_tap,
    spawn_discovery,
};
use srs_view::Scene;
use std::collections::{BTreeSet, HashMap};
use std::io::Write;
use std::net::TcpListener;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    version,
    about = "SRS live view: every topic of a prefix and the scene, to Foxglove over WebSocket"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Address to listen on. Anything but loopback lets everyone who reaches the port see every
    /// topic (no authentication): ask for it explicitly.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port to listen on (0: any free port; the line printed on stdout says which).
    #[arg(long, default_value_t = 8765)]
    port: u16,
}

const DISCOVERY_PERIOD: Duration = Duration::from_millis(250);
/// Services viewed at most (every topic of 200 snakes): a prefix holding more (a runaway or
/// hostile publisher) costs the view no more than that.
const MAX_TAPS: usize = 1800;

fn is_loopback(host: &str) -> bool {
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|a| a.is_loopback())
}

fn raw_channel(name: TopicName) -> Result<Arc<RawChannel>> {
    let service = name.service_name();
    ChannelBuilder::new(service.clone())
        .message_encoding(srs_view::RAW_ENCODING)
        .schema(srs_view::raw_schema(name.topic))
        .add_metadata("type_name", srs_recorder::type_name(name.topic))
        .build_raw()
        .with_context(|| format!("the channel of {service}"))
}

fn main() -> Result<()> {
    let mut args = Args::parse();
    if std::env::var_os("RUST_LOG").is_none() {
        // The foxglove server logs an ERROR line for each bad request of a client (a subscribe
        // to an unknown channel, a reset connection): a client could flood the log with them.
        // The bridge logs every connection itself. RUST_LOG set by the user wins.
        // SAFETY: at the start of main, before any other thread exists.
        unsafe {
            std::env::set_var("RUST_LOG", "info,foxglove::websocket::connected_client=off");
        }
    }
    init_tracing(args.common.log_format);
    args.common.wait = WaitMode::Poll;
    args.common.poll_interval_us = args.common.poll_interval_us.min(1000);
    if !is_loopback(&args.host) {
        tracing::warn!(host = %args.host, "listening beyond loopback: everyone who reaches the port sees every topic");
    }
    let listener = TcpListener::bind((args.host.as_str(), args.port))
        .with_context(|| format!("listening on {}:{}", args.host, args.port))?;
    let addr = listener.local_addr()?;
    let server = WebSocketServer::new()
        .name("srs-view")
        .bind("127.0.0.1", 0)
        .start_blocking()
        .context("starting the Foxglove WebSocket server")?;
    let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
    std::thread::Builder::new()
        .name("view-listen".into())
        .spawn(move || bridge::serve(listener, inner))?;

    let shell = Shell::new("view", "foxglove", &args.common)?;
    let found_rx = spawn_discovery(iox_config(&args.common.prefix)?, DISCOVERY_PERIOD)
        .context("starting discovery")?;
    let node = open_node(
        &args.common.prefix,
        &format!("view.foxglove.{}.taps", args.common.snake),
    )?;
    tracing::info!(%addr, prefix = %args.common.prefix, "live view");
    println!("listening on ws://{addr}");
    std::io::stdout().flush()?;

    let mut taps: HashMap<TopicName, (Arc<RawChannel>, Box<dyn Tap>)> = HashMap::new();
    let mut scene_channels: HashMap<String, Arc<RawChannel>> = HashMap::new();
    let mut scene = Scene::new();
    let mut buf = Vec::new();
    let mut outs = Vec::new();
    let mut next_loss_check = Instant::now();
    let mut reported_lost = 0;
    let mut warned_full = false;
    let mut failed: HashMap<TopicName, (Instant, u32)> = HashMap::new();
    shell.run(|ctx| {
        if let Ok(listing) = found_rx.try_recv() {
            let found = listing.unwrap_or_else(|e| {
                tracing::warn!(error = %e, "discovery");
                BTreeSet::new()
            });
            for name in found {
                if taps.contains_key(&name)
                    || failed.get(&name).is_some_and(|&(next, _)| ctx.now < next)
                {
                    continue;
                }
                if taps.len() >= MAX_TAPS {
                    if !warned_full {
                        warned_full = true;
                        ctx.report_error(&anyhow::anyhow!(
                            "more than {MAX_TAPS} services in the prefix: the rest are not viewed"
                        ));
                    }
                    break;
                }
                // The tap first: a channel is advertised only for a service that opened.
                let opened = open_tap(&node, name)
                    .map_err(anyhow::Error::from)
                    .and_then(|t| Ok((raw_channel(name)?, t)));
                match opened {
                    Ok(t) => {
                        tracing::info!(service = %name.service_name(), "viewing");
                        failed.remove(&name);
                        taps.insert(name, t);
                    }
                    Err(e) => {
                        // Reported once; tried again after 1 s, 2 s, … up to a minute.
                        let tries = failed.get(&name).map_or(0, |&(_, n)| n);
                        let wait = Duration::from_secs(1 << tries.min(6));
                        failed.insert(name, (ctx.now + wait, tries + 1));
                        if tries == 0 {
                            ctx.report_error(
                                &e.context(format!("subscribing to {}", name.service_name())),
                            );
                        }
                    }
                }
            }
        }
        for (name, (channel, tap)) in taps.iter_mut() {
            tap.drain(&mut |bytes, _h| {
                let now = srs_runtime::now_ns();
                if channel.has_sinks() {
                    srs_view::raw_message(bytes, &mut buf);
                    channel.log_with_meta(&buf, PartialMetadata::with_log_time(now));
                }
                outs.extend(scene.ingest(*name, bytes, now));
            })?;
        }
        let now = srs_runtime::now_ns();
        if ctx.now >= next_loss_check {
            next_loss_check = ctx.now + Duration::from_secs(1);
            let lost: u64 = taps.values().map(|(_, t)| t.stats().lost).sum();
            if lost > reported_lost {
                reported_lost = lost;
                ctx.report_error(&anyhow::anyhow!(
                    "the view's taps missed {lost} samples so far (it polls too slowly)"
                ));
            }
        }
        outs.extend(scene.tick(now));
        for o in outs.drain(..) {
            let channel = match scene_channels.get(&o.topic) {
                Some(c) => c,
                None => {
                    let c = ChannelBuilder::new(o.topic.clone())
                        .message_encoding(o.kind.message_encoding())
                        .schema(o.kind.schema())
                        .build_raw()
                        .with_context(|| format!("the channel {}", o.topic))?;
                    scene_channels.entry(o.topic.clone()).or_insert(c)
                }
            };
            channel.log_with_meta(&o.data, PartialMetadata::with_log_time(now));
        }
        Ok(Flow::Continue)
    })?;
    let received: u64 = taps.values().map(|(_, t)| t.stats().received).sum();
    tracing::info!(
        services = taps.len(),
        received,
        missed = reported_lost,
        "live view stopped"
    );
    // Dropping the shutdown handle aborts the client tasks at once.
    drop(server.stop());
    Ok(())
}
