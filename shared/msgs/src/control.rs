//! The supervisor's control channel (docs/architecture.md#supervision):
//! `srs ps|restart|stop|start|swap` send one [`ControlRequest`] over iceoryx2 request-response to
//! the launcher of a prefix and get one [`ControlResponse`] back.

use crate::FixedStr;
use srs_msgs_derive::{Layout, WireEnum};

/// The request-response service of a prefix's supervisor.
pub const CONTROL_SERVICE: &str = "srs/control";

/// What the supervisor is asked to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, WireEnum)]
#[repr(u8)]
pub enum ControlOp {
    /// The roles with their state, pid, uptime, restarts and message rates (JSON in `text`).
    Ps = 1,
    /// Stop the role (SIGTERM) and start it again at once.
    Restart = 2,
    /// Stop the role and keep it stopped.
    Stop = 3,
    /// Start a stopped role.
    Start = 4,
    /// Start `implementation` for the role, then stop the one running.
    Swap = 5,
}

impl ControlOp {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Ps,
            2 => Self::Restart,
            3 => Self::Stop,
            4 => Self::Start,
            5 => Self::Swap,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::ControlRequest/v1")]
pub struct ControlRequest {
    /// [`ControlOp`] as u8.
    pub op: u8,
    _reserved: [u8; 7],
    pub role: FixedStr<30>,
    /// For [`ControlOp::Swap`]: the implementation to run.
    pub implementation: FixedStr<30>,
}

impl ControlRequest {
    pub fn new(op: ControlOp, role: FixedStr<30>, implementation: FixedStr<30>) -> Self {
        Self {
            op: op as u8,
            _reserved: [0; 7],
            role,
            implementation,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::ControlResponse/v1")]
pub struct ControlResponse {
    /// 1: done; 0: refused, `text` says why.
    pub ok: u8,
    _reserved: [u8; 7],
    /// What was done, the refusal, or (for `Ps`) a JSON array of the roles.
    pub text: FixedStr<4000>,
}

impl ControlResponse {
    /// A response; a text past the capacity is cut and marked with `…`.
    pub fn new(ok: bool, text: &str) -> Self {
        let text = FixedStr::new_marked(text);
        Self {
            ok: u8::from(ok),
            _reserved: [0; 7],
            text,
        }
    }
}
