//! The sensing role: telemetry + mocap → snake state.

use anyhow::{Context, Result};
use clap::Parser;
use serde::Deserialize;
use srs_control::hall::HallCalibration;
use srs_msgs::{MocapFrame, SnakeState, Telemetry};
use srs_runtime::{CommonArgs, Flow, Shell, init_tracing};
use srs_sensing::{Calibration, RobotAngles, Sensing, SensingConfig};

#[derive(Parser)]
#[command(
    version,
    about = "SRS sensing: telemetry and motion capture to snake state"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

/// Where bending angles come from.
#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
enum Angles {
    /// The robot's own on-board calibration (telemetry `angle`).
    #[default]
    Robot,
    /// The raw Hall readings through `[hall]` (telemetry `raw`).
    Hall,
}

/// `--config` file; every field optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    #[serde(default)]
    angles: Angles,
    /// The sensor curve for `angles = "hall"` (default: the simulator's).
    hall: Option<HallCalibration>,
    /// Heading/speed window before a gait period was measured, s.
    default_window: Option<f64>,
    /// Mocap older than this leaves the pose invalid, s.
    pose_timeout: Option<f64>,
}

fn load_config(args: &CommonArgs) -> Result<(SensingConfig, Option<HallCalibration>)> {
    let mut cfg = SensingConfig::default();
    let Some(path) = &args.config else {
        return Ok((cfg, None));
    };
    let text = srs_msgs::files::read_input(path, "sensing config")?;
    let file: ConfigFile = toml::from_str(&text)
        .with_context(|| format!("parsing sensing config {}", path.display()))?;
    for (name, v) in [
        ("default_window", file.default_window),
        ("pose_timeout", file.pose_timeout),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v > 0.0)
        {
            anyhow::bail!(
                "sensing config {}: {name} must be a positive number of seconds, got {v}",
                path.display()
            );
        }
    }
    cfg.default_window = file.default_window.unwrap_or(cfg.default_window);
    cfg.pose_timeout = file.pose_timeout.unwrap_or(cfg.pose_timeout);
    let hall = match file.angles {
        Angles::Robot => None,
        Angles::Hall => {
            let h = file.hall.unwrap_or_default();
            h.validate()
                .map_err(|e| anyhow::anyhow!("sensing config {}: hall.{e}", path.display()))?;
            Some(h)
        }
    };
    Ok((cfg, hall))
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    match load_config(&args.common)? {
        (cfg, Some(hall)) => serve(&args.common, Sensing::with_calibration(cfg, hall)),
        (cfg, None) => serve(&args.common, Sensing::with_calibration(cfg, RobotAngles)),
    }
}

fn serve<C: Calibration>(common: &CommonArgs, mut sensing: Sensing<C>) -> Result<()> {
    let mut shell = Shell::new("sensing", "sensing", common)?;
    let mut telemetry = shell.subscriber::<Telemetry>()?;
    let mut mocap = shell.subscriber::<MocapFrame>()?;
    let mut state = shell.publisher::<SnakeState>()?;
    let common = common.clone();
    shell.run(|ctx| {
        // Mocap first, so the state published for a telemetry sample has the newest pose.
        while let Some(m) = mocap.recv()? {
            if let Err(e) = sensing.on_mocap(&m) {
                ctx.report_error(&e.into());
            }
        }
        while let Some(t) = telemetry.recv()? {
            match sensing.on_telemetry(&t) {
                Ok(s) => {
                    state.send_at(s, common.stamp_for(t.header.stamp_ns))?;
                }
                Err(e) => ctx.report_error(&e.into()),
            }
        }
        Ok(Flow::Continue)
    })
}
