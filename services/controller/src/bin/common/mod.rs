//! The shell shared by `srs-ilc` and `srs-pid`: same inputs, same output.

use anyhow::Result;
use clap::Parser;
use srs_controller::{Controller, ControllerConfig};
use srs_msgs::{GaitCommand, SnakeState, Steering};
use srs_runtime::{CommonArgs, Flow, Shell, init_tracing};
use std::time::{Duration, Instant};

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
    let cfg = match &args.common.config {
        Some(p) => ControllerConfig::load(p)?,
        None => ControllerConfig::default(),
    };
    let mut controller = build(&cfg)?;
    let mut shell = Shell::new("controller", implementation, &args.common)?;
    let mut state = shell.subscriber::<SnakeState>()?;
    let mut steering = shell.subscriber::<Steering>()?;
    let mut commands = shell.publisher::<GaitCommand>()?;
    let period = Duration::from_secs_f64(1.0 / cfg.gait.command_rate);
    let mut next = Instant::now();
    let snake = args.common.snake;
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
            commands.send(controller.command(snake))?;
            next = ctx.now + period;
        }
        ctx.wake_at(next);
        Ok(Flow::Continue)
    })
}
