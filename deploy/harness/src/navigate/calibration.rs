//! `--calibration FILE` of `srs plan` and `srs navigate`: the box sides of a scenario's robot from
//! a table written by `srs calibrate` (speed, turning bound and primitives stay the scenario's,
//! as the paper plans with a constant 0.12 m/s and 9° per step).

use anyhow::{Context, Result};
use srs_scenario::{Robot, Scenario};
use std::path::Path;

/// The paper's safety factor: boxes about 50 % wider than the widest measured body (§5.3).
pub const BOX_SAFETY: f64 = 1.5;

/// Loads a scenario, with its box sides from a calibration table when one is given.
pub fn load_scenario(path: &Path, calibration: Option<&Path>) -> Result<Scenario> {
    let mut sc =
        Scenario::load(path).with_context(|| format!("loading scenario {}", path.display()))?;
    let Some(cal) = calibration else {
        return Ok(sc);
    };
    let text = srs_msgs::files::read_input(cal, "calibration")?;
    // The rows are `[[robot.calibration]]` tables: read them through the scenario schema.
    let holder = Scenario::from_toml_str(&format!(
        "name = \"calibration\"\n[robot]\nstep = 1.0\nprimitives = 1\n{text}"
    ))
    .with_context(|| format!("parsing calibration {}", cal.display()))?;
    let rows = holder.robot.map(|r| r.calibration).unwrap_or_default();
    anyhow::ensure!(
        !rows.is_empty(),
        "calibration {}: no [[robot.calibration]] rows",
        cal.display()
    );
    let robot = sc.robot.as_ref().with_context(|| {
        format!(
            "scenario {}: no [robot] section to calibrate",
            path.display()
        )
    })?;
    let mut p = robot.params();
    p.box_width = None;
    p.box_max_shift = None;
    p.calibration = rows
        .into_iter()
        .map(|mut r| {
            r.left *= BOX_SAFETY;
            r.right *= BOX_SAFETY;
            r
        })
        .collect();
    sc.robot = Some(Robot::from_params(&p).with_context(|| {
        format!(
            "calibration {} does not fit scenario {}",
            cal.display(),
            path.display()
        )
    })?);
    Ok(sc)
}
