//! Runs a pipeline file (docs/supervision.md): which binary serves each role, with what arguments, in what
//! order. [`pipeline`] is the file and its checks (pure); [`launcher`] runs it.

pub mod graph;
pub mod launcher;
pub mod pipeline;
pub mod systemd;

pub use graph::{EXTERNAL, Edge, Layout, Placed, Snake, TopicRef};
pub use launcher::{Launcher, LauncherOptions, RunOutcome, SafeState, StopHandle};
pub use pipeline::{
    Alternative, Intensity, Pipeline, PipelineError, RestartPolicy, RoleSpec, Supervision,
};
