//! `srs-sim --fil-link PATH`: firmware in the loop. The robot's master and module firmware
//! (`srs_sim::fil`) run on the physics in real time; the master's UART is a pseudo-terminal
//! whose other end is linked at PATH, so `srs-radio --port PATH` talks to it as to the XBee's
//! serial port. The bytes are paced at `--baud` both ways.
//!
//! Faults for tests and bench checks, by signal (`srs fil cut|noise` sends them):
//! * SIGUSR1 pulls the cable: the pty is closed and PATH removed; the next SIGUSR1 plugs a
//!   fresh pty in at PATH (the radio service reopens it). The dead man's vent is logged with its
//!   delay after the cut and after the last command.
//! * SIGUSR2 injects a burst of line noise (`--fil-noise-bytes` bytes each way); one second
//!   later the framing counters of the burst are logged.

use anyhow::{Context, Result, bail};
use serialport::{SerialPort, TTYPort};
use srs_msgs::{MocapFrame, WorldSpec};
use srs_runtime::{CommonArgs, Flow, Shell, now_ns};
use srs_sim::Sim;
use srs_sim::fil::{FilConfig, FilRobot, ValveEvent};
use srs_sim::robot::mocap;
use srs_wire::DecoderStats;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct FilArgs {
    /// Firmware in the loop: be the robot, its UART a pseudo-terminal linked at this path.
    #[arg(long, value_name = "PATH")]
    pub fil_link: Option<PathBuf>,
    /// UART line rate both ways, bit/s (8N1); the pty is paced to it.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// The master's control rate (gait clock and I2C round), Hz.
    #[arg(long, default_value_t = 100.0)]
    pub fil_tick_hz: f64,
    /// The robot's telemetry rate, Hz.
    #[arg(long, default_value_t = 60.0)]
    pub fil_telemetry_hz: f64,
    /// Bytes each way a SIGUSR2 noise burst spans.
    #[arg(long, default_value_t = 120)]
    pub fil_noise_bytes: usize,
}

/// The robot's end of the line: a pty pair (the robot keeps the far end open too, so a radio
/// service that closes and reopens it never makes the line hang up) and the link to it.
struct Pty {
    master: TTYPort,
    _far: TTYPort,
    link: PathBuf,
}

impl Pty {
    fn plug(link: &Path) -> Result<Self> {
        let (mut master, far) = TTYPort::pair().context("creating a pseudo-terminal")?;
        let name = far.name().context("the pseudo-terminal has no name")?;
        for fd in [master.as_raw_fd(), far.as_raw_fd()] {
            // SAFETY: setting a flag on descriptors this process owns; no role is started from
            // here, but a pty end inherited by a child would hide the hang-up of a cut.
            unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
        }
        master.set_timeout(Duration::ZERO)?;
        match std::fs::symlink_metadata(link) {
            Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(link)
                .with_context(|| format!("replacing the old link {}", link.display()))?,
            Ok(_) => bail!(
                "--fil-link {}: exists and is not a symbolic link; refusing to replace it",
                link.display()
            ),
            Err(_) => {}
        }
        std::os::unix::fs::symlink(&name, link)
            .with_context(|| format!("linking {} to {name}", link.display()))?;
        tracing::info!(link = %link.display(), pty = %name, "robot UART plugged in");
        Ok(Self {
            master,
            _far: far,
            link: link.to_owned(),
        })
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.link);
    }
}

pub fn run(
    common: &CommonArgs,
    args: &FilArgs,
    link: &Path,
    sim: Sim,
    world: Option<WorldSpec>,
    dt: f64,
) -> Result<()> {
    let cfg = FilConfig {
        baud: args.baud,
        tick_hz: args.fil_tick_hz,
        telemetry_hz: args.fil_telemetry_hz,
        ..FilConfig::default()
    };
    let mocap_period = 1.0 / sim.params().sensors.mocap_rate_hz;
    let mut robot = FilRobot::new(sim, cfg).context("starting the firmware")?;
    let mut shell = Shell::new("robot", "fil", common)?;
    let cut_signal = shell.signal_flag(libc::SIGUSR1)?;
    let noise_signal = shell.signal_flag(libc::SIGUSR2)?;
    shell.set_tick(Duration::from_millis(1));
    let snake = common.snake;
    let _world = world
        .map(|w| crate::publish_world(&shell, snake, w))
        .transpose()?;
    let mut mocap_pub = shell.publisher::<MocapFrame>()?;
    let mut pty = Some(Pty::plug(link)?);
    tracing::info!(
        baud = cfg.baud,
        tick_hz = cfg.tick_hz,
        telemetry_hz = cfg.telemetry_hz,
        "firmware in the loop: master and {} modules on the physics",
        robot.sim().modules()
    );

    let mut buf = [0u8; 512];
    let mut out = Vec::new();
    let mut next_mocap = 0.0;
    let mut frame = 0u64;
    let mut cut_at: Option<f64> = None;
    let mut noise_report: Option<(f64, DecoderStats)> = None;
    let mut dropped_unread = 0u64;
    let start = Instant::now();
    shell.run(|ctx| {
        let t = robot.sim().time();
        if cut_signal.swap(false, Ordering::Relaxed) {
            if pty.take().is_some() {
                robot.cut_line();
                cut_at = Some(t);
                tracing::info!(sim_t = t, "robot UART cut (SIGUSR1)");
            } else {
                match Pty::plug(link) {
                    Ok(p) => pty = Some(p),
                    Err(e) => ctx.report_error(&e),
                }
            }
        }
        if noise_signal.swap(false, Ordering::Relaxed) {
            robot.inject_noise(args.fil_noise_bytes);
            noise_report = Some((t + 1.0, *robot.decoder_stats()));
            tracing::info!(bytes = args.fil_noise_bytes, "line noise burst (SIGUSR2)");
        }
        if let Some(p) = &mut pty {
            loop {
                match p.master.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => robot.receive(&buf[..n]),
                    Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                        break;
                    }
                    Err(e) => {
                        ctx.report_error(&anyhow::anyhow!("reading the robot UART: {e}"));
                        break;
                    }
                }
            }
        }

        let target = start.elapsed().as_secs_f64();
        while robot.sim().time() + dt * 0.5 < target {
            match robot.step(dt)? {
                Some(ValveEvent::Vented {
                    since_last_command_s,
                }) => {
                    let after_cut_ms = cut_at.map(|c| (robot.sim().time() - c) * 1e3);
                    tracing::info!(
                        after_last_command_ms = since_last_command_s * 1e3,
                        after_cut_ms,
                        dead_man_trips = robot.master_stats().dead_man_trips,
                        "every chamber vented"
                    );
                    cut_at = None;
                }
                Some(ValveEvent::Driven) => tracing::info!("valves driven"),
                None => {}
            }
            let ts = robot.sim().time();
            if ts + 1e-9 >= next_mocap {
                next_mocap += mocap_period;
                frame += 1;
                let mut m = mocap(robot.sim_mut(), snake, frame)?;
                let stamp = now_ns();
                m.capture_ns = stamp;
                mocap_pub.send_at(m, stamp)?;
            }
        }

        robot.take_outgoing(&mut out);
        if let Some(p) = &mut pty {
            let mut rest = out.as_slice();
            while !rest.is_empty() {
                match p.master.write(rest) {
                    Ok(0) => break,
                    Ok(n) => rest = &rest[n..],
                    Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                        break;
                    }
                    Err(e) => {
                        ctx.report_error(&anyhow::anyhow!("writing the robot UART: {e}"));
                        break;
                    }
                }
            }
            // Nobody reading the far end: the XBee would have sent them into the air anyway.
            dropped_unread += rest.len() as u64;
        }
        out.clear();

        if let Some((at, before)) = noise_report
            && robot.sim().time() >= at
        {
            noise_report = None;
            let now = *robot.decoder_stats();
            let (to_robot, to_station) = robot.lines();
            tracing::info!(
                frames_ok = now.frames_ok - before.frames_ok,
                bad_checksum = now.bad_checksum - before.bad_checksum,
                truncated = now.truncated - before.truncated,
                bad_escape = now.bad_escape - before.bad_escape,
                garbage_bytes = now.garbage_bytes - before.garbage_bytes,
                corrupted_to_robot = to_robot.corrupted,
                corrupted_to_station = to_station.corrupted,
                dead_man_trips = robot.master_stats().dead_man_trips,
                unread_bytes_dropped = dropped_unread,
                "robot framing after the noise burst"
            );
        }
        ctx.wake_at(start + Duration::from_secs_f64(robot.sim().time() + dt));
        Ok(Flow::Continue)
    })
}
