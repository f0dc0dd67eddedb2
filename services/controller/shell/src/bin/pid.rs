//! `srs-pid`: the controller role with the appendix's PID baseline.
mod common;

fn main() -> anyhow::Result<()> {
    common::run("pid", srs_controller::Controller::pid)
}
