//! `srs-radio`: the link role over a real XBee (or anything speaking its API frames on a serial
//! port): the latest gait command goes out at the command rate, telemetry frames come in and are
//! published with link quality. An unplugged port publishes link-down telemetry and is reopened
//! with backoff; a bad frame costs that frame only.

use anyhow::{Context, Result};
use clap::Parser;
use srs_msgs::{GaitCommand, Telemetry};
use srs_radio::{RadioConfig, RadioLink};
use srs_runtime::{CommonArgs, Flow, Shell, init_tracing, now_ns};
use srs_wire::Mode;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    version,
    about = "SRS radio link: gait commands out, telemetry in, over an XBee serial port"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Serial port of the base station's XBee (e.g. /dev/ttyUSB0, or a pseudo-terminal).
    #[arg(long)]
    port: String,
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// XBee API mode: 1 (unescaped) or 2 (escaped).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    api_mode: u8,
    /// 64-bit address of the robot's radio, hex (FFFF broadcasts).
    #[arg(long, default_value = "FFFF", value_parser = parse_hex)]
    dest: u64,
    #[arg(long, default_value_t = 4)]
    modules: usize,
    /// The robot's telemetry rate, Hz (checked against the line).
    #[arg(long, default_value_t = 60.0)]
    telemetry_hz: f32,
    /// Commands per second (the robot vents after 250 ms without one).
    #[arg(long, default_value_t = 30.0)]
    command_hz: f32,
}

fn parse_hex(s: &str) -> Result<u64, String> {
    u64::from_str_radix(s.trim_start_matches("0x"), 16)
        .map_err(|e| format!("{s:?} is not a hex address: {e}"))
}

fn open(port: &str, baud: u32) -> Result<serialport::TTYPort> {
    serialport::new(port, baud)
        .timeout(Duration::from_millis(1))
        .open_native()
        .with_context(|| format!("opening serial port {port} at {baud} baud"))
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    let cfg = RadioConfig {
        mode: if args.api_mode == 1 {
            Mode::Unescaped
        } else {
            Mode::Escaped
        },
        dest64: args.dest,
        baud: args.baud,
        modules: args.modules,
        telemetry_hz: args.telemetry_hz,
        command_hz: args.command_hz,
    };
    let mut link = RadioLink::new(cfg)?;
    let b = link.budget();
    tracing::info!(port = %args.port, baud = args.baud, utilisation = b.utilisation, "link budget fits");
    let mut shell = Shell::new("link", "radio", &args.common)?;
    shell.set_tick(Duration::from_millis(2));
    let mut commands = shell.subscriber::<GaitCommand>()?;
    let mut telemetry = shell.publisher::<Telemetry>()?;
    let snake = args.common.snake;
    let mut port = match open(&args.port, args.baud) {
        Ok(p) => Some(p),
        Err(e) => {
            tracing::warn!(error = %format!("{e:#}"), "serial port not available; retrying");
            None
        }
    };
    let mut backoff = Duration::from_millis(100);
    let mut reopen_at = Instant::now() + backoff;
    let period = Duration::from_secs_f64(1.0 / f64::from(args.command_hz.max(4.0)));
    let mut next_cmd = Instant::now();
    let mut latest: Option<GaitCommand> = None;
    let mut buf = [0u8; 512];
    let mut frame = [0u8; 256];
    let mut down_since: Option<Instant> = port.is_none().then(Instant::now);
    let mut reported = (*link.decoder_stats(), link.stats());
    let mut next_report = Instant::now();
    shell.run(|ctx| {
        while let Some(c) = commands.recv()? {
            latest = Some(c);
        }
        if port.is_none() && ctx.now >= reopen_at {
            match open(&args.port, args.baud) {
                Ok(p) => {
                    tracing::info!(port = %args.port, "serial port open");
                    port = Some(p);
                    backoff = Duration::from_millis(100);
                    down_since = None;
                }
                Err(e) => {
                    ctx.report_error(&e);
                    backoff = (backoff * 2).min(Duration::from_secs(2));
                    reopen_at = ctx.now + backoff;
                }
            }
        }
        let mut failed: Option<std::io::Error> = None;
        if let Some(p) = port.as_mut() {
            loop {
                match p.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => {
                        for t in link.on_bytes(&buf[..n], now_ns(), snake) {
                            telemetry.send(t)?;
                        }
                    }
                    // A signal (e.g. the SIGTERM that stops us) is no broken line.
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::TimedOut
                                | std::io::ErrorKind::WouldBlock
                                | std::io::ErrorKind::Interrupted
                        ) =>
                    {
                        break;
                    }
                    Err(e) => {
                        failed = Some(e);
                        break;
                    }
                }
            }
            if failed.is_none() && ctx.now >= next_cmd {
                next_cmd = ctx.now + period;
                if let Some(c) = &latest {
                    match link.encode_command(c, now_ns(), &mut frame) {
                        Ok(n) => {
                            if let Err(e) = p.write_all(&frame[..n]) {
                                failed = Some(e);
                            }
                        }
                        Err(e) => ctx.report_error(&e.into()),
                    }
                }
            }
        }
        if let Some(e) = failed {
            tracing::warn!(error = %e, "serial link lost; reopening");
            ctx.report_error(&anyhow::anyhow!("serial link lost: {e}"));
            port = None;
            down_since = Some(ctx.now);
            reopen_at = ctx.now + backoff;
        }
        // While down, say so at the telemetry rate, so nobody mistakes silence for a still robot.
        if let Some(since) = down_since
            && ctx.now.duration_since(since) >= Duration::from_millis(100)
        {
            telemetry.send(link.link_down(snake))?;
            down_since = Some(ctx.now);
        }
        // Framing and link counters, checked once a second and logged when a frame was lost:
        // what a burst of noise cost.
        if ctx.now >= next_report {
            next_report = ctx.now + Duration::from_secs(1);
            let now = (*link.decoder_stats(), link.stats());
            let errors = |(d, l): &(srs_wire::DecoderStats, srs_radio::LinkStats)| {
                (
                    d.dropped(),
                    d.garbage_bytes,
                    l.telemetry_lost,
                    l.bad_payload,
                )
            };
            if errors(&now) != errors(&reported) {
                let (d, l) = &now;
                tracing::info!(
                    frames_ok = d.frames_ok,
                    bad_checksum = d.bad_checksum,
                    truncated = d.truncated,
                    bad_escape = d.bad_escape,
                    oversize = d.oversize,
                    malformed = d.malformed,
                    garbage_bytes = d.garbage_bytes,
                    telemetry_ok = l.telemetry_ok,
                    telemetry_lost = l.telemetry_lost,
                    bad_payload = l.bad_payload,
                    commands_sent = l.commands_sent,
                    "link counters"
                );
                let dropped = d.dropped() + l.bad_payload;
                if dropped > reported.0.dropped() + reported.1.bad_payload {
                    ctx.report_error(&anyhow::anyhow!(
                        "{dropped} telemetry frames dropped so far ({} bad checksum, {} truncated, \
                         {} bad escape, {} bad payload)",
                        d.bad_checksum,
                        d.truncated,
                        d.bad_escape,
                        l.bad_payload
                    ));
                }
            }
            reported = now;
        }
        ctx.wake_at(next_cmd.min(ctx.now + Duration::from_millis(2)));
        Ok(Flow::Continue)
    })
}
