//! The TOML schema exactly as written in `deploy/scenarios/*.toml`.
//!
//! These structs only mirror the file (serde, unknown fields refused); `crate::validate` turns them
//! into the checked public types.

use serde::{Deserialize, Serialize};

use crate::{CalibrationRow, RobotParams};

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    pub name: String,
    pub duration: Option<f64>,
    pub seed: Option<i64>,
    pub arena: Option<RawArena>,
    pub start: Option<RawStart>,
    pub goal: Option<RawGoal>,
    pub robot: Option<RawRobot>,
    #[serde(default)]
    pub obstacle: Vec<RawObstacle>,
    pub obstacles: Option<RawObstacleGrid>,
    pub study: Option<RawStudy>,
    pub gait: Option<RawGait>,
    pub ilc: Option<RawIlc>,
    pub variation: Option<RawVariation>,
    pub sweep: Option<RawSweep>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawArena {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStart {
    pub pose: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGoal {
    pub pose: [f64; 3],
    pub position_tolerance: f64,
    pub heading_tolerance: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobot {
    pub speed: Option<f64>,
    pub step: f64,
    pub alpha_max: Option<f64>,
    pub primitives: i64,
    pub box_width: Option<f64>,
    pub box_max_shift: Option<f64>,
    #[serde(default)]
    pub calibration: Vec<RawCalibration>,
}

impl RawRobot {
    pub fn into_params(self) -> RobotParams {
        RobotParams {
            speed: self.speed,
            step: self.step,
            alpha_max: self.alpha_max,
            primitives: self.primitives,
            box_width: self.box_width,
            box_max_shift: self.box_max_shift,
            calibration: self
                .calibration
                .iter()
                .map(|c| CalibrationRow {
                    offset: c.offset,
                    speed: c.speed,
                    left: c.left,
                    right: c.right,
                    radius: c.radius,
                })
                .collect(),
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCalibration {
    pub offset: f64,
    pub speed: f64,
    pub left: f64,
    pub right: f64,
    pub radius: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObstacle {
    pub center: [f64; 2],
    pub diameter: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObstacleGrid {
    pub diameter: f64,
    pub grid_x: Vec<f64>,
    pub grid_y: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStudy {
    pub counts: [i64; 2],
    pub trials_per_count: i64,
    pub seed: i64,
    pub time_limit: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGait {
    pub frequency: f64,
    pub phase_delay: Option<f64>,
    pub steering_offset: Option<f64>,
    pub duty: Option<f64>,
    pub supply_psi: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawIlc {
    pub gain: Option<f64>,
    pub open_loop_periods: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawVariation {
    pub chamber_gain: Option<f64>,
    pub flow_rate: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSweep {
    pub frequencies: Vec<f64>,
    pub phase_delay: Option<f64>,
    pub repeats: Option<i64>,
}
