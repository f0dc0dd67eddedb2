//! Motion capture over OptiTrack NatNet (paper §2: the snake's markers tracked by OptiTrack
//! cameras; §5.3: the pose for closed-loop navigation), as a library without sockets or IPC:
//!
//! - [`codec`]: NatNet datagrams (the `natnet` crate's layouts for bitstreams 3.0, 3.1, 4.0,
//!   4.1, plus the rigid-body marker descriptions it keeps raw), each bad one a clear error;
//! - [`client`]: the client session (NAT_CONNECT, NAT_REQUEST_MODELDEF, keep-alives, frame
//!   accounting, silence) that turns frames into [`srs_msgs::MocapFrame`]s per snake;
//! - [`mapping`]: which data set of a frame is which snake, head to tail, in our world;
//! - [`clock`]: the mocap clock on ours;
//! - [`server`]: the server side, for the simulator to stream its markers as Motive would;
//! - [`config`]: the role's configuration file, the axis mapping included.
//!
//! The `srs-mocap` binary (package srs-mocap-shell, `shell/src/main.rs`) is the shell: sockets,
//! the iceoryx2 ports, the heartbeat.

pub mod client;
pub mod clock;
pub mod codec;
pub mod config;
pub mod mapping;
pub mod server;

/// A `recv_from` error that costs nothing but the call: an ICMP error for an earlier send (the
/// peer not up yet) or a signal. The NatNet client and the sim's server both skip these.
pub fn transient_recv_error(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::Interrupted
            | std::io::ErrorKind::ConnectionRefused
            | std::io::ErrorKind::ConnectionReset
    )
}

pub use client::{Action, Client, ClientError, Health, Note, Received, Stats, TimeBase};
pub use config::{AxisMap, ConfigError, MocapConfig};
pub use server::{Dest, NatNetServer, SceneSnake, ServerSetup, Shot};

#[cfg(test)]
mod tests;
