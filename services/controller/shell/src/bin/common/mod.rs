//! The shell shared by `srs-ilc` and `srs-pid`: same inputs, same output.
//!
//! Warm restart of the ILC (docs/run-state.md): before its own publisher exists, a starting controller
//! looks for its predecessor's last command, first on the command topic (history 1, delivered
//! only while that predecessor still runs and sends, as in a swap), then in the checkpoint the
//! predecessor saved before each command (after a crash). It resumes from either if it is an
//! ILC command of this snake with learned values, and the checkpoint only if it is of this
//! format, config and snake and not behind the command on the topic; otherwise it starts fresh
//! (a refused checkpoint is logged at warn with the file and the reason). The launcher removes
//! the checkpoints when a pipeline starts and stops, so none outlives its run.

use anyhow::{Context, Result};
use clap::Parser;
use iceoryx2::service::port_factory::PortFactory as _;
use srs_controller::{Checkpoint, ConfigId, Controller, ControllerConfig, Resume, ResumeContext};
use srs_msgs::{GaitCommand, SnakeState, Steering};
use srs_runtime::{CommonArgs, Flow, Shell, Sub, init_tracing, open_pubsub};
use std::time::{Duration, Instant};

/// How long a starting ILC waits for a live predecessor's last command: it sends at the command
/// rate (≥ 4 Hz, 30 Hz by default), and the history arrives with its next send.
const HISTORY_WAIT: Duration = Duration::from_millis(200);

#[derive(Parser)]
#[command(
    version,
    about = "SRS controller: snake state and steering to gait commands"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
}

pub fn run(
    implementation: &str,
    build: fn(&ControllerConfig) -> Result<Controller, srs_controller::ControllerError>,
) -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    let (cfg, config_id) = match &args.common.config {
        Some(p) => (
            ControllerConfig::load(p)?,
            // The run's identity in the checkpoints: learned under other settings is not resumed.
            ConfigId::of_file(
                &p.display().to_string(),
                &std::fs::read(p)
                    .with_context(|| format!("reading controller config {}", p.display()))?,
            ),
        ),
        None => (ControllerConfig::default(), ConfigId::builtin()),
    };
    let mut controller = build(&cfg)?;
    let mut shell = Shell::new("controller", implementation, &args.common)?;
    let snake = args.common.snake;
    let modules = cfg.gait.modules;
    // Only the ILC has learned state to keep.
    let checkpoint = controller
        .ilc_stage()
        .is_some()
        .then(|| srs_runtime::Checkpoint::new(&args.common.prefix, "controller", snake));
    let resume = checkpoint.as_ref().and_then(|c| {
        let ctx = ResumeContext {
            snake,
            modules,
            config: config_id.clone(),
            seen: None,
        };
        resume_point(&shell, c, ctx)
    });
    let mut state = shell.subscriber::<SnakeState>()?;
    let mut steering = shell.subscriber::<Steering>()?;
    let mut commands = shell.publisher::<GaitCommand>()?;
    if let Some((r, source)) = resume {
        match Controller::ilc_resumed(&cfg, &r) {
            Ok(c) => {
                controller = c;
                commands.resume_seq(r.seq);
                tracing::info!(
                    source,
                    seq = r.seq,
                    "resumed ILC at iteration {}",
                    r.ilc.iteration
                );
            }
            Err(e) => tracing::info!(source, reason = %e, "cannot resume; starting fresh"),
        }
    }
    // A failing save is reported once, not at the command rate.
    let mut saving = true;
    let period = Duration::from_secs_f64(1.0 / cfg.gait.command_rate);
    let mut next = Instant::now();
    shell.run(|ctx| {
        while let Some(s) = steering.recv()? {
            controller.on_steering(&s);
        }
        let mut fresh = false;
        while let Some(s) = state.recv()? {
            match controller.on_state(&s) {
                Ok(()) => fresh = true,
                Err(e) => ctx.report_error(&e.into()),
            }
        }
        // The command rate keeps the robot's dead man fed even while sensing restarts.
        if ctx.now >= next || (fresh && controller.acts_per_sample()) {
            let mut cmd = controller.command(snake);
            if let Some(c) = &checkpoint {
                // Before the send, so the checkpoint is never behind what anyone received.
                cmd.header.seq = commands.seq() + 1;
                cmd.header.snake = snake;
                match c.save(&Checkpoint::of_command(&cmd, &config_id)) {
                    Ok(()) => saving = true,
                    Err(e) if saving => {
                        saving = false;
                        ctx.report_error(&e.context("a restart will start fresh"));
                    }
                    Err(_) => {}
                }
            }
            commands.send(cmd)?;
            next = ctx.now + period;
        }
        ctx.wake_at(next);
        Ok(Flow::Continue)
    })
}

/// The predecessor's last command and where it came from, if there is one to resume from.
fn resume_point(
    shell: &Shell,
    checkpoint: &srs_runtime::Checkpoint,
    mut ctx: ResumeContext,
) -> Option<(Resume, &'static str)> {
    match last_command(shell, ctx.snake) {
        Ok(Some(c)) => match Resume::from_command(&c, ctx.snake, ctx.modules) {
            Ok(r) => return Some((r, "command history")),
            Err(e) => {
                tracing::info!(reason = %e, "not resuming from the command history");
                ctx.seen = Some(c);
            }
        },
        Ok(None) => {}
        Err(e) => tracing::warn!(error = %format!("{e:#}"), "reading the command history"),
    }
    let found = match checkpoint.load::<serde_json::Value>() {
        Ok(Some(v)) => srs_controller::decode_checkpoint(v, &ctx).map_err(anyhow::Error::new),
        Ok(None) => return None,
        Err(e) => Err(e),
    };
    match found {
        Ok(r) => Some((r, "checkpoint")),
        Err(e) => {
            tracing::warn!(file = %checkpoint.path().display(), reason = %format!("{e:#}"),
                "refused the checkpoint; starting cold");
            None
        }
    }
}

/// The newest command on this snake's command topic, if a live publisher delivers its history
/// within [`HISTORY_WAIT`]. Without one (the supervisor removed a crashed predecessor's ports)
/// there is nothing to wait for.
fn last_command(shell: &Shell, snake: u16) -> Result<Option<GaitCommand>> {
    let service = open_pubsub::<GaitCommand>(shell.node(), snake)?;
    if service.dynamic_config().number_of_publishers() == 0 {
        return Ok(None);
    }
    let mut sub =
        Sub::<GaitCommand>::open(shell.node(), snake).context("subscribing to the commands")?;
    let end = Instant::now() + HISTORY_WAIT;
    loop {
        if let Some(c) = sub.latest()? {
            return Ok(Some(c));
        }
        if Instant::now() >= end {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
