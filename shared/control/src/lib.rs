//! Control laws shared by the base station, the simulator and the robot firmware.
//!
//! `no_std`, no allocation, `libm` for the math, so the module and master
//! controllers can link it unchanged.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]

pub mod gait;
pub mod hall;
pub mod ilc;
pub mod pid;

pub use gait::{
    ChamberValves, Gait, GaitError, GaitOutput, GaitParams, Half, MAX_MODULES, MAX_PWM_PERIOD_S,
    ModuleDrive,
};
