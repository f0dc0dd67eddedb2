//! The bridge role (issue 11): iceoryx2 is host-local, so topics that must reach another base
//! station or host are mirrored over Zenoh by one `srs-bridge` process per station.
//!
//! This library is the part without I/O: the configuration and its routes ([`config`]), key
//! expressions and port names ([`keys`]), the envelope that carries a payload's type and layout
//! and the checks made on arrival ([`envelope`]), duplicate suppression by origin and sequence
//! number ([`dedup`]), the counters `srs ps` shows ([`status`]) and the latency statistics of
//! `srs-bridge bench` ([`stats`]). The binary (package srs-bridge-shell, `shell/`) wires them to
//! iceoryx2 and Zenoh.
//!
//! Loops and duplicates: a sample bridged in is published by a port named `bridge:in:<station>`,
//! and the outgoing side skips every sample whose iceoryx2 publisher bears such a name (this
//! bridge's or another's on the same host); Zenoh subscriptions take remote samples only and drop
//! any sent under this station's name; a topic of a snake is configured in one direction only;
//! and the receiving side drops a sample whose (station, publisher, seq) it has already passed on.

pub mod config;
pub mod dedup;
pub mod envelope;
pub mod keys;
pub mod stats;
pub mod status;

pub use config::{BridgeConfig, ConfigError, InRoute, Mode, OutRoute, Plan, Source};
pub use dedup::{Dedup, SourceKey, Verdict};
pub use envelope::{Admitted, Envelope, Layout, Refusal, admit};

/// Runs `$body` with `$m` bound to the payload type of `$topic`.
#[macro_export]
macro_rules! with_topic_type {
    ($topic:expr, $m:ident => $body:expr) => {{
        use $crate::__msgs as msgs;
        match $topic {
            msgs::Topic::Telemetry => {
                type $m = msgs::Telemetry;
                $body
            }
            msgs::Topic::Mocap => {
                type $m = msgs::MocapFrame;
                $body
            }
            msgs::Topic::State => {
                type $m = msgs::SnakeState;
                $body
            }
            msgs::Topic::World => {
                type $m = msgs::World;
                $body
            }
            msgs::Topic::PlanRequest => {
                type $m = msgs::PlanRequest;
                $body
            }
            msgs::Topic::Path => {
                type $m = msgs::Path;
                $body
            }
            msgs::Topic::Steering => {
                type $m = msgs::Steering;
                $body
            }
            msgs::Topic::Command => {
                type $m = msgs::GaitCommand;
                $body
            }
            msgs::Topic::Heartbeat => {
                type $m = msgs::Heartbeat;
                $body
            }
        }
    }};
}

/// Runs `$body` once for the payload type of every topic.
#[macro_export]
macro_rules! for_each_topic {
    ($m:ident => $body:expr) => {
        for topic in $crate::__msgs::Topic::ALL {
            $crate::with_topic_type!(topic, $m => $body);
        }
    };
}

#[doc(hidden)]
pub use srs_msgs as __msgs;
