//! The curvature sensor: its calibration curve lives in the shared control crate, so the
//! simulator, the sensing service and the module firmware use the same one.

pub use srs_control::hall::HallCalibration;
