//! `srs-ilc`: the controller role with iterative learning control (paper Eq. 5).
mod common;

fn main() -> anyhow::Result<()> {
    common::run("ilc", srs_controller::Controller::ilc)
}
