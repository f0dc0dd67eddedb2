//! Planar dynamics of the WPI SRS-4 soft snake (paper §3, docs/algorithms.md#eq-2-4-dynamics).
//!
//! Pure library, no IPC: one [`Sim`] per snake, stepped by the caller.
//!
//! # Model
//! * Body: `N` constant-curvature modules joined by rigid connectors, rigid
//!   end caps at head and tail. Shape is prescribed by the actuators; the
//!   unknowns are the planar rigid motion (x, y, θ) of the body frame.
//! * Body frame: origin at the centre of mass ("centroid"), x axis along the
//!   mass-weighted mean tangent, pointing to the head. `θ` is that axis in
//!   the world, counter-clockwise positive.
//! * Curvature sign: `κ > 0` bends the module to the left (counter-clockwise
//!   when walking towards the head). Chamber **A** (the one a positive
//!   half-period of Eq. 1 pressurises) is on the right-hand side.
//! * Valves → chamber pressures (first-order fill/vent, a supply whose flow
//!   rises over seconds after start-up) → bend through the second-order
//!   response of Eq. 4 (two real poles τ1, τ2).
//! * Ground: anisotropic Coulomb friction (μ_t along, μ_n across the body),
//!   regularised over `v_reg`. Newton–Euler for the body (Eq. 2–3 summed over
//!   the links, the joint forces cancel), integrated by backward Euler with a
//!   Newton solve so the stiff regularised friction is stable at 1 ms.
//! * Turning: a positive steering offset φ turns the snake counter-clockwise
//!   (left, θ increasing); negative φ clockwise. Checked in `tests/physics.rs`.

pub mod checkpoint;
pub mod fil;
mod params;
pub mod robot;
mod sensors;
mod sim;
pub mod trial;
pub mod xbee;

pub use params::{
    ActuatorParams, BodyParams, FrictionParams, IntegratorParams, KPA_PER_PSI,
    MAX_POINTS_PER_MODULE, MAX_STEP_S, MIN_STEP_S, SafetyParams, SensorParams, SimParams,
    VariationParams,
};
pub use sensors::HallCalibration;
pub use sim::{ChamberVariation, MAX_MARKERS, MocapFrame, Pose, SensorSample, Sim};
pub use srs_control::{GaitOutput, GaitParams, MAX_MODULES};
pub use srs_geom::{Point2, Vector2};

/// Errors of the simulator API.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("parameter {name} = {value}: {why}")]
    Param {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("step {0} s outside [1 µs, 1 ms]")]
    Step(f64),
    #[error("command drives {got} modules, the snake has {have}")]
    ModuleMismatch { got: usize, have: usize },
    #[error("valve duty {value} of module {module} outside [0, 1]")]
    Duty { module: usize, value: f32 },
    #[error("command time {0} is not finite")]
    CommandTime(f64),
    #[error("invalid gait command: {0}")]
    Gait(#[from] srs_control::GaitError),
    #[error("reading parameters: {0}")]
    Io(#[from] std::io::Error),
    /// The parameters file is unreadable or over the size limit (refused before parsing).
    #[error(transparent)]
    Read(#[from] srs_msgs::files::ReadError),
    #[error("parsing parameters: {0}")]
    Toml(#[from] toml::de::Error),
}
