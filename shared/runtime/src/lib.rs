//! The service shell of every SRS role binary (docs/architecture.md#layering).
//!
//! A role binary is: parse [`CommonArgs`] (plus its own), build its pure state machine, open its
//! ports through the [`Shell`], and hand a step closure to [`Shell::run`]. The shell owns the
//! iceoryx2 node, the heartbeat, readiness, signals and the receive loop, in either wait mode:
//!
//! * `poll`: the step runs in a loop, sleeping `--poll-interval-us` between passes (0 = spin).
//!   Cheapest hop (well under 1 µs) but burns a core while spinning.
//! * `event`: publishers also notify an event service of the same topic and the loop sleeps in an
//!   iceoryx2 WaitSet until a notification, or a timerfd armed for the next tick, heartbeat or
//!   asked-for wake-up (to the nanosecond; the WaitSet's own timeout is whole milliseconds).
//!   Costs a wake-up (tens of µs on this VM) per hop and no CPU while idle.
//!
//! Large payloads go without a copy: [`Pub::send_in_place`] fills the loaned shared-memory
//! sample and [`Sub::recv_ref`] reads it where it lies.
//!
//! `cargo bench -p srs-loadgen-shell --bench hop` and `srs loadtest` measure both modes.

mod args;
mod checkpoint;
mod cleanup;
mod clock;
mod error;
mod ports;
mod prefix;
mod raw_pub;
mod rundir;
mod services;
mod shell;
mod tap;
mod waitset;

pub use args::{ClockMode, CommonArgs, LogFormat, WaitMode};
pub use checkpoint::{CHECKPOINT_FORMAT, Checkpoint};
pub use cleanup::{cleanup_dead_nodes, cleanup_prefix, prefix_files};
pub use clock::now_ns;
pub use error::{FileUse, IoxOpenError, OpenError, ReceiveError, SendError};
pub use ports::{Pub, Received, Sub, SubStats, iox_config, open_event, open_node, open_pubsub};
pub use prefix::{MAX_PREFIX_LEN, PrefixError, parse_prefix, validate_prefix};
pub use raw_pub::{RawPub, RawSendError, live_publishers, open_raw_pub};
pub use rundir::{
    LOCK_FILE, MAX_FILE_SIZE, PrefixLock, RunDir, RunDirError, run_base, run_dir_path,
    supervisor_pid, this_command, utc,
};
pub use services::{
    CheckError, HeldService, Incompatible, Mismatch, NodeRef, SUPERVISOR_NODE, Settings,
    StationEvent, StationPubSub, Value, attached_nodes, check_services, create_service,
    diagnose_event, diagnose_pubsub, existing_event, existing_pubsub, mismatches, required_event,
    required_pubsub, station_event, station_pubsub,
};
pub use shell::{Ctx, Flow, Shell, init_tracing};
pub use tap::{ListError, Listing, Tap, discover, open_tap, payload_bytes, spawn_discovery};
pub use waitset::Attached;

/// Re-exported so role crates name one dependency for the contracts.
pub use srs_msgs as msgs;
