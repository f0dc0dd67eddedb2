//! The service shell of every SRS role binary (DESIGN §1–2).
//!
//! A role binary is: parse [`CommonArgs`] (plus its own), build its pure state machine, open its
//! ports through the [`Shell`], and hand a step closure to [`Shell::run`]. The shell owns the
//! iceoryx2 node, the heartbeat, readiness, signals and the receive loop, in either wait mode:
//!
//! * `poll`: the step runs in a loop, sleeping `--poll-interval-us` between passes (0 = spin).
//!   Cheapest hop (well under 1 µs) but burns a core while spinning.
//! * `event`: publishers also notify an event service of the same topic and the loop sleeps in an
//!   iceoryx2 WaitSet until a notification, a tick or the heartbeat is due. Costs a wake-up
//!   (tens of µs on this VM) per hop and no CPU while idle.
//!
//! `cargo bench -p srs-runtime --bench hop` measures both.

mod args;
mod checkpoint;
mod cleanup;
mod clock;
mod ports;
mod shell;

pub use args::{ClockMode, CommonArgs, LogFormat, WaitMode};
pub use checkpoint::{Checkpoint, remove_checkpoints};
pub use cleanup::{cleanup_dead_nodes, cleanup_prefix};
pub use clock::now_ns;
pub use ports::{Pub, Sub, SubStats, iox_config, open_pubsub};
pub use shell::{Ctx, Flow, Shell, init_tracing};

/// Re-exported so role crates name one dependency for the contracts.
pub use srs_msgs as msgs;
