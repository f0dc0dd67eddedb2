//! `srs-bridge`: the bridge role. Mirrors the topics its config names between this station's
//! iceoryx2 domain and Zenoh (`srs/<station>/<snake>/<topic>`), and serves its routes and the
//! remote stations it hears on `srs/bridge/<station>` for `srs ps`.
//!
//! `srs-bridge bench` measures latency and loss across the bridge against the local hop;
//! `srs-bridge certs` makes a test CA, station certificates and passwords.

mod bench;
mod certs;
mod peers;
mod relay;

use anyhow::{Context, Result, anyhow};
use clap::{Parser, Subcommand};
use iceoryx2::prelude::*;
use relay::{Shared, inbound, outbound};
use srs_bridge::keys::station_from_hostname;
use srs_bridge::{BridgeConfig, status};
use srs_runtime::msgs::{ControlOp, ControlRequest, ControlResponse, RoleState};
use srs_runtime::{CommonArgs, Flow, Shell, now_ns};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Parser)]
#[command(
    version,
    about = "SRS bridge: mirrors chosen topics between this station's iceoryx2 domain and Zenoh, across stations and hosts"
)]
struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Subcommand)]
enum Cmd {
    /// Latency and loss of N snakes' telemetry at a rate: local hop vs across two bridges.
    Bench(bench::BenchArgs),
    /// A test CA, a certificate and key per station, and their passwords (see docs/bridge-security.md).
    Certs(certs::CertsArgs),
}

fn main() -> Result<()> {
    let args = Args::parse();
    match args.cmd {
        Some(Cmd::Bench(b)) => {
            srs_runtime::init_tracing(args.common.log_format);
            bench::run(&b)
        }
        Some(Cmd::Certs(c)) => certs::run(&c),
        None => run(args.common),
    }
}

fn hostname() -> Option<String> {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into the buffer we own.
    if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } != 0 {
        return None;
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    std::str::from_utf8(&buf[..end]).ok().map(str::to_owned)
}

/// The longest refusal kept in the status (it must fit `srs ps`'s answer with the rest).
const MAX_REFUSAL_LEN: usize = 400;

fn run(common: CommonArgs) -> Result<()> {
    peers::init_tracing(common.log_format);
    let path = common.config.clone().ok_or_else(|| {
        anyhow!(
            "srs-bridge needs --config FILE: this station's name, how it reaches the others and which topics go out and come in (e.g. deploy/config/bridge-station.toml)"
        )
    })?;
    let text = srs_runtime::msgs::files::read_input(&path, "bridge config")?;
    let host_station = hostname().as_deref().and_then(station_from_hostname);
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let plan = BridgeConfig::parse(&text)
        .and_then(|c| {
            c.relative_to(dir)
                .resolve(host_station.as_deref(), common.snake)
        })
        .and_then(|mut p| p.load_secrets().map(|()| p))
        .with_context(|| format!("bridge config {}", path.display()))?;
    tracing::info!(station = %plan.station, mode = plan.mode.as_str(), out = plan.out.len(),
        inbound = plan.inbound.len(), "bridging");
    let (err_tx, err_rx) = mpsc::channel();
    let shared = Arc::new(Shared::new(plan, common.prefix.clone(), err_tx));

    let mut shell = Shell::new("bridge", "zenoh", &common)?;
    shell.set_tick(Duration::from_millis(50));
    let server = status_server(&shell, &shared.plan.station)?;
    let out = relay::spawn("bridge-out", {
        let s = Arc::clone(&shared);
        let (wait, interval) = (common.wait, common.poll_interval());
        move |ready| outbound::run(s, wait, interval, ready)
    })?;
    let (tx, rx) = mpsc::channel();
    let inb = relay::spawn("bridge-in", {
        let s = Arc::clone(&shared);
        move |ready| inbound::run(s, rx, tx, ready)
    })?;
    let opener = std::thread::Builder::new()
        .name("bridge-open".into())
        .spawn({
            let s = Arc::clone(&shared);
            move || relay::open_session(&s)
        })
        .context("starting the session thread")?;

    let expected = shared.plan.expected_stations();
    let mut threads = vec![("outbound", Some(out)), ("inbound", Some(inb))];
    let mut degraded: Option<String> = None;
    let mut next_info = Instant::now();
    let mut gate = relay::Gate::default();
    let result = shell.run(|ctx| {
        for why in peers::take() {
            let mut why: String = why.chars().take(MAX_REFUSAL_LEN).collect();
            why.insert_str(0, "Zenoh refused a peer: ");
            shared.status().peer_refused(&why);
            // One report per kind of refusal at a time; digits (addresses, ports) apart.
            let kind: String = why
                .chars()
                .filter(|c| !c.is_ascii_digit())
                .take(80)
                .collect();
            gate.report(&shared, &kind, why);
        }
        while let Ok(e) = err_rx.try_recv() {
            ctx.report_error(&anyhow!(e));
        }
        for (name, handle) in &mut threads {
            if handle.as_ref().is_some_and(|h| h.is_finished()) {
                let h = handle.take().expect("checked");
                return Err(match h.join() {
                    Ok(Ok(())) => anyhow!("the {name} relay stopped"),
                    Ok(Err(e)) => e.context(format!("the {name} relay failed")),
                    Err(_) => anyhow!("the {name} relay panicked"),
                });
            }
        }
        if ctx.now >= next_info
            && let Some(s) = shared.session.get()
        {
            let peers = s.info().peers_zid().wait().count();
            let routers = s.info().routers_zid().wait().count();
            let mut st = shared.status();
            st.session.peers = peers;
            st.session.routers = routers;
            next_info = ctx.now + Duration::from_millis(500);
        }
        let why = shared.status().degraded(&expected);
        if why != degraded {
            match &why {
                Some(w) => tracing::warn!(reason = %w, "bridge degraded"),
                None => tracing::info!("bridge connected"),
            }
            degraded = why.clone();
        }
        ctx.set_state(if why.is_some() {
            RoleState::Degraded
        } else {
            RoleState::Ready
        });
        while let Some(req) = server
            .receive()
            .map_err(|e| anyhow!("receiving a status request: {e:?}"))?
        {
            let response = match ControlOp::from_u8(req.payload().op) {
                Some(ControlOp::Ps) => {
                    ControlResponse::new(true, &shared.status().to_json(now_ns(), 4000))
                }
                _ => ControlResponse::new(
                    false,
                    "the bridge answers `ps` only; control its role through the supervisor",
                ),
            };
            if let Err(e) = req.send_copy(response) {
                tracing::debug!(error = ?e, "status answer not delivered");
            }
        }
        Ok(Flow::Continue)
    });
    shared.stop();
    for (name, handle) in threads {
        if let Some(h) = handle {
            match h.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    tracing::warn!(error = %format!("{e:#}"), "the {name} relay failed while stopping")
                }
                Err(_) => tracing::warn!("the {name} relay panicked while stopping"),
            }
        }
    }
    let _ = opener.join();
    if let Some(s) = shared.session.get()
        && let Err(e) = s.close().wait()
    {
        tracing::debug!(error = %e, "closing the Zenoh session");
    }
    result
}

type StatusServer =
    iceoryx2::port::server::Server<ipc::Service, ControlRequest, (), ControlResponse, ()>;

/// `srs/bridge/<station>`: `srs ps` asks it for the routes and remote stations.
fn status_server(shell: &Shell, station: &str) -> Result<StatusServer> {
    let name = status::service_name(station);
    shell
        .node()
        .service_builder(&ServiceName::new(&name).map_err(|e| anyhow!("bad service name {name:?}: {e:?}"))?)
        .request_response::<ControlRequest, ControlResponse>()
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating the bridge's status service {name}"))?
        .server_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating the status server on {name} (is another bridge of station {station} running in this prefix?)"))
}
